"""The ground station's transport: one :class:`Link` (and one I/O thread) per connection,
messages routed by system id to a :class:`~flocking.gcs.vehicle_handle.VehicleHandle` per
vehicle, a GCS heartbeat, optional signing, and a .tlog of everything in and out.

Several vehicles may share a connection (one UDP port, one radio); a :class:`StationLinks` holds
the links of a fleet and finds each vehicle's handle wherever it was heard.
"""

from __future__ import annotations

import threading

from flocking.base.clock import Clock, WallClock
from flocking.gcs.vehicle_handle import VehicleHandle
from flocking.mavlink import signing
from flocking.mavlink.endpoint import MavEndpoint
from flocking.mavlink.mav import mavlink
from flocking.mavlink.tlog import TlogWriter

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
        Period of the GCS heartbeat, mission time (ArduPilot's GCS failsafe counts it in its
        own time, which is the mission's).
    clock : Clock or None
        Mission time (a wall clock when None).
    on_fault : callable(thread name, exception) or None
        Told when the I/O thread stops on an unexpected exception (see
        :class:`~flocking.mavlink.endpoint.MavEndpoint`).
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
        clock: Clock | None = None,
        on_fault=None,
    ):
        self.url = url
        self.clock = clock if clock is not None else WallClock()
        self.sysid = source_system
        self.tlog = tlog
        self.heartbeat_period = heartbeat_period
        self.heartbeats = True
        self._next_heartbeat = -float("inf")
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
            clock=self.clock,
            on_fault=on_fault,
        )
        self.signed = key is not None
        if key is not None:
            signing.enable(self.endpoint.conn, key)

    @property
    def mav(self):
        """The connection's codec; use only to build messages, never to send them."""
        return self.endpoint.mav

    def start(self) -> Link:
        """Start the link's I/O thread; returns the link, for chaining."""
        self.endpoint.start()
        return self

    def stop(self) -> None:
        """Stop the I/O thread and close the connection."""
        self.endpoint.stop()

    @property
    def alive(self) -> bool:
        """Whether the I/O thread still serves the link (False before start, after stop, or
        once it stopped on a fault: nothing sent on it goes out)."""
        return self.endpoint.alive

    def send(self, msg) -> None:
        """Queue ``msg`` for the I/O thread (safe from any thread)."""
        self.endpoint.post(msg)

    def enable_signing(self, key: signing.SecretKey, initial_timestamp: int | None = None) -> None:
        """Start signing with ``key`` (after the vehicles have it); runs in the I/O thread.
        ``initial_timestamp`` [10 us since 2015]: the first stamp (now when None)."""
        self.endpoint.call(lambda ep: signing.enable(ep.conn, key, initial_timestamp))
        self.signed = True

    def handle(self, sysid: int) -> VehicleHandle | None:
        """The handle of vehicle ``sysid``, or None while it has not been heard."""
        with self._lock:
            return self._handles.get(sysid)

    def handles(self) -> dict[int, VehicleHandle]:
        """Every vehicle heard so far: system id -> handle (a copy)."""
        with self._lock:
            return dict(self._handles)

    def wait_for(self, sysids, timeout: float) -> bool:
        """Wait until every system id in ``sysids`` has been heard (``timeout`` [s] mission
        time)."""

        def heard() -> bool:
            with self._lock:
                return all(s in self._handles for s in sysids)

        return self.clock.wait_for(heard, self.clock.now() + timeout)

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
                h = self._handles[sysid] = VehicleHandle(self, sysid, clock=self.clock)
                self._heard.notify_all()
                self._next_heartbeat = -float("inf")  # a new vehicle hears the station at once
        h.deliver(msg)

    def _on_tick(self, ep) -> float | None:
        """The GCS heartbeat when due; returns when it is due next (mission time)."""
        if not self.heartbeats:
            return None
        now = self.clock.now()
        if now >= self._next_heartbeat:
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
        return self._next_heartbeat

    def _on_sent(self, ep, msg) -> None:
        if self.tlog is not None:
            self.tlog.write(msg)


class StationLinks:
    """The links of one fleet and the vehicles heard on them.

    Parameters
    ----------
    links : list of Link
    """

    def __init__(self, links: list[Link], clock: Clock | None = None):
        self.links = list(links)
        self.clock = (
            clock if clock is not None else (self.links[0].clock if self.links else WallClock())
        )

    def start(self) -> StationLinks:
        """Start every link; returns the station, for chaining."""
        for link in self.links:
            link.start()
        return self

    def stop(self) -> None:
        """Stop every link."""
        for link in self.links:
            link.stop()

    def __enter__(self) -> StationLinks:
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
        streams). ``timeout`` [s] mission time."""

        def found() -> dict[int, VehicleHandle]:
            return {s: h for s, h in self.vehicles().items() if h.heartbeat is not None}

        self.clock.wait_for(lambda: all(s in found() for s in sysids), self.clock.now() + timeout)
        got = found()
        missing = sorted(set(sysids) - set(got))
        if missing:
            raise TimeoutError(f"vehicles not heard: {missing}")
        return {s: got[s] for s in sysids}
