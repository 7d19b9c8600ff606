"""The ground station's transport: one :class:`Link` (and one I/O thread) per connection,
messages routed by system id to a :class:`~flocking.gcs.vehicle_handle.VehicleHandle` per
vehicle, a GCS heartbeat, optional signing, and a .tlog of everything in and out.

Several vehicles may share a connection (one UDP port, one radio); a :class:`Station` holds
the links of a fleet and finds each vehicle's handle wherever it was heard.
"""

from __future__ import annotations

import threading
import time

from flocking.gcs import signing
from flocking.gcs.endpoint import MavEndpoint
from flocking.gcs.mav import mavlink
from flocking.gcs.tlog import TlogWriter
from flocking.gcs.vehicle_handle import VehicleHandle

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190


class Link:
    """The station's end of one MAVLink connection.

    Parameters
    ----------
    url : str
        pymavlink spelling: ``udpin:0.0.0.0:14550`` (vehicles send to us, shared port),
        ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:...``, or a serial device.
    source_system, source_component : int
        The station's ids (SYSID_MYGCS on the vehicles must equal ``source_system``).
    key : SecretKey or None
        Sign everything sent and accept only messages signed with this key.
    tlog : TlogWriter or None
        Where every message in and out is logged.
    heartbeat_period : float, [s]
        Wall-clock period of the GCS heartbeat (1 s; shorter for time-scaled simulations).
    """

    def __init__(
        self,
        url: str,
        source_system: int = GCS_SYSID,
        source_component: int = GCS_COMPID,
        key: signing.SecretKey | None = None,
        tlog: TlogWriter | None = None,
        heartbeat_period: float = 1.0,
        baud: int = 57600,
    ):
        self.url = url
        self.sysid = source_system
        self.tlog = tlog
        self.heartbeat_period = heartbeat_period
        self.heartbeats = True
        self._next_heartbeat = 0.0
        self._handles: dict[int, VehicleHandle] = {}
        self._lock = threading.Lock()
        self._heard = threading.Condition(self._lock)
        self.endpoint = MavEndpoint(
            url,
            source_system,
            source_component,
            self._on_message,
            self._on_tick,
            self._on_sent,
            baud=baud,
            name=f"station link {url}",
        )
        self.signed = key is not None
        if key is not None:
            signing.enable(self.endpoint.conn, key)

    @property
    def mav(self):
        """The connection's codec; use only to build messages, never to send them."""
        return self.endpoint.mav

    def start(self) -> Link:
        self.endpoint.start()
        return self

    def stop(self) -> None:
        self.endpoint.stop()

    def send(self, msg) -> None:
        """Queue ``msg`` for the I/O thread (safe from any thread)."""
        self.endpoint.post(msg)

    def enable_signing(self, key: signing.SecretKey, initial_timestamp: int | None = None) -> None:
        """Start signing with ``key`` (after the vehicles have it); runs in the I/O thread.
        ``initial_timestamp`` [10 us since 2015]: the first stamp (now when None)."""
        self.endpoint.call(lambda ep: signing.enable(ep.conn, key, initial_timestamp))
        self.signed = True

    def handle(self, sysid: int) -> VehicleHandle | None:
        with self._lock:
            return self._handles.get(sysid)

    def handles(self) -> dict[int, VehicleHandle]:
        with self._lock:
            return dict(self._handles)

    def wait_for(self, sysids, timeout: float) -> bool:
        """Wait until every system id in ``sysids`` has been heard (wall seconds)."""
        end = time.monotonic() + timeout
        with self._heard:
            while not all(s in self._handles for s in sysids):
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._heard.wait(left)
        return True

    # --- I/O thread ---------------------------------------------------------------------
    def _on_message(self, ep, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(msg)
        sysid = msg.get_srcSystem()
        if sysid == self.sysid:
            return
        with self._lock:
            h = self._handles.get(sysid)
            if h is None:
                h = self._handles[sysid] = VehicleHandle(self, sysid)
                self._heard.notify_all()
                self._next_heartbeat = 0.0  # a new vehicle hears the station at once
        h.deliver(msg)

    def _on_tick(self, ep) -> None:
        now = time.monotonic()
        if self.heartbeats and now >= self._next_heartbeat:
            ep.send(
                mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_GCS,
                    mavlink.MAV_AUTOPILOT_INVALID,
                    0,
                    0,
                    mavlink.MAV_STATE_ACTIVE,
                    3,
                )
            )
            self._next_heartbeat = now + self.heartbeat_period

    def _on_sent(self, ep, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(msg)


class Station:
    """The links of one fleet and the vehicles heard on them.

    Parameters
    ----------
    links : list of Link
    """

    def __init__(self, links: list[Link]):
        self.links = list(links)

    def start(self) -> Station:
        for link in self.links:
            link.start()
        return self

    def stop(self) -> None:
        for link in self.links:
            link.stop()

    def __enter__(self) -> Station:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def vehicles(self) -> dict[int, VehicleHandle]:
        """Every vehicle heard so far, by system id (duplicates across links: the first)."""
        out: dict[int, VehicleHandle] = {}
        for link in self.links:
            for s, h in link.handles().items():
                out.setdefault(s, h)
        return out

    def duplicates(self) -> list[int]:
        """System ids heard on more than one link (two vehicles with one id)."""
        seen: dict[int, int] = {}
        for link in self.links:
            for s in link.handles():
                seen[s] = seen.get(s, 0) + 1
        return sorted(s for s, k in seen.items() if k > 1)

    def wait_for(self, sysids, timeout: float) -> dict[int, VehicleHandle]:
        """Wait until every id in ``sysids`` has sent its autopilot's HEARTBEAT on some link;
        return their handles. Any message makes a handle, but a vehicle is discovered by its
        heartbeat: until then its armed state, its mode and its parameter encoding are
        unknown (a vehicle that starts before the station is first heard by whatever it
        streams)."""
        end = time.monotonic() + timeout
        while True:
            found = {s: h for s, h in self.vehicles().items() if h.heartbeat is not None}
            if all(s in found for s in sysids):
                return {s: found[s] for s in sysids}
            if time.monotonic() > end:
                missing = sorted(set(sysids) - set(found))
                raise TimeoutError(f"vehicles not heard: {missing}")
            time.sleep(0.01)
