"""Helpers for the MAVLink tests: free loopback ports and a plain pymavlink ground station
(independent of flocking.gcs.link). Importing it skips the test module without pymavlink."""

from __future__ import annotations

import contextlib
import heapq
import os
import socket
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
mavutil = pytest.importorskip("pymavlink.mavutil")

M = mavutil.mavlink
SCALE = 10.0  # simulated seconds per wall-clock second in these tests
ORIGIN = (47.3977, 8.5456, 488.0)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def settled_at(st, sysid, ned, tol):
    """Vehicle ``sysid`` reports LOCAL_POSITION_NED within ``tol`` of ``ned``, at rest."""
    m = st.local(sysid)
    if m is None:
        return False
    err = np.hypot(np.hypot(m.x - ned[0], m.y - ned[1]), m.z - ned[2])
    return err < tol and np.linalg.norm([m.vx, m.vy, m.vz]) < 0.05


class PlainStation:
    """A ground station written directly on pymavlink, one connection per URL, one thread.

    It sends a GCS heartbeat every ``1 / scale`` wall seconds (1 Hz in simulated time) while
    ``heartbeats`` is true, and remembers the latest message of each type per system.
    """

    def __init__(self, urls, scale: float = SCALE, sysid: int = 255, compid: int = 190):
        urls = [urls] if isinstance(urls, str) else urls
        self.conns = [
            mavutil.mavlink_connection(u, source_system=sysid, source_component=compid)
            for u in urls
        ]
        self.route: dict[int, object] = {}
        self.latest: dict[tuple[int, str], object] = {}
        self.history: list = []
        self.scale = scale
        self.heartbeats = True
        self._next_hb = 0.0
        self.on_pump = None  # called on every pump iteration (e.g. to stream a message)

    def close(self):
        for c in self.conns:
            c.close()

    def pump(self, seconds: float = 0.0, until=None, what: str = "condition") -> bool:
        end = time.monotonic() + seconds
        while True:
            for c in self.conns:
                while True:
                    m = c.recv_msg()
                    if m is None:
                        break
                    if m.get_type() == "BAD_DATA":
                        continue
                    s = m.get_srcSystem()
                    self.route.setdefault(s, c)
                    self.latest[(s, m.get_type())] = m
                    self.history.append(m)
            if self.on_pump is not None:
                self.on_pump()
            now = time.monotonic()
            if self.heartbeats and now >= self._next_hb:
                for c in self.conns:
                    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_hb = now + 1.0 / self.scale
            if until is not None and until():
                return True
            if now > end:
                if until is not None:
                    raise AssertionError(f"timed out waiting for {what}")
                return False
            time.sleep(0.002)

    def wait_vehicles(self, sysids, seconds=10.0):
        self.pump(seconds, lambda: all(s in self.route for s in sysids), "heartbeats")

    def mav(self, sysid):
        return self.route[sysid].mav

    def command(self, sysid, cmd, *params, seconds=5.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.history)
        self.mav(sysid).command_long_send(sysid, 1, cmd, 0, *p)

        def acked():
            return any(
                m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == sysid and m.command == cmd
                for m in self.history[n0:]
            )

        self.pump(seconds, acked, f"COMMAND_ACK {cmd} from {sysid}")
        ack = [
            m
            for m in self.history[n0:]
            if m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == sysid and m.command == cmd
        ][0]
        return ack.result

    def set_mode(self, sysid, name) -> int:
        num = {v: k for k, v in mavutil.mode_mapping_acm.items()}[name]
        return self.command(sysid, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, num)

    def set_origin(self, sysid, origin=ORIGIN):
        """Send the EKF origin, then ask for the vehicle's (one with GPS keeps its own and
        does not answer the first, as ArduCopter's EKF3)."""
        lat, lon, alt = origin
        self.mav(sysid).set_gps_global_origin_send(
            sysid, int(lat * 1e7), int(lon * 1e7), int(alt * 1e3)
        )
        self.mav(sysid).command_long_send(
            sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
            0, 0, 0, 0, 0, 0,
        )  # fmt: skip
        self.pump(5.0, lambda: (sysid, "GPS_GLOBAL_ORIGIN") in self.latest, "GPS_GLOBAL_ORIGIN")

    def position_target(self, sysid, ned, mask=3576, vel=(0, 0, 0), target=None):
        self.mav(sysid).set_position_target_local_ned_send(
            0,
            sysid if target is None else target,
            1,
            M.MAV_FRAME_LOCAL_NED,
            mask,
            *ned,
            *vel,
            0,
            0,
            0,
            0,
            0,
        )

    def local(self, sysid):
        return self.latest.get((sysid, "LOCAL_POSITION_NED"))

    def heartbeat_of(self, sysid):
        return self.latest.get((sysid, "HEARTBEAT"))

    def armed(self, sysid) -> bool:
        hb = self.heartbeat_of(sysid)
        return bool(hb and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def mode(self, sysid) -> str | None:
        hb = self.heartbeat_of(sysid)
        return None if hb is None else mavutil.mode_mapping_acm.get(hb.custom_mode)

    def fresh_local(self, sysid, after_ms: int):
        m = self.local(sysid)
        return m if m is not None and m.time_boot_ms > after_ms else None


class UdpRelay:
    """A UDP relay between vehicles and a station: vehicles send to :attr:`port`, the relay
    hands each datagram to :meth:`relay` (to the station's ``udpin`` port, or to every
    vehicle it has heard) and calls :meth:`tick` every ``poll`` seconds at least. Subclasses
    set up their own state, then call :meth:`_start`."""

    name = "udp relay"
    poll = 0.01  # [s] wall

    def __init__(self, station_port: int, clock=None):
        import threading

        from flocking.base.clock import WallClock

        # on a lockstep clock the relay is one of its I/O loops (mission time waits for it)
        self.clock = clock if clock is not None else WallClock()
        self._io = None
        self.station = ("127.0.0.1", station_port)
        self.vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vside.bind(("127.0.0.1", 0))
        self.port = self.vside.getsockname()[1]
        self.sside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sside.bind(("127.0.0.1", 0))
        self.vehicles: set = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)

    def _start(self) -> None:
        self._io = self.clock.io(self.name, self.poll)
        self._thread.start()

    def relay(self, data: bytes, to_station: bool, now: float) -> None:
        """One datagram from a vehicle (``to_station``) or from the station."""
        raise NotImplementedError

    def tick(self, now: float) -> float | None:
        """After every poll (``now``: the clock's time [s]); returns when it must run again
        (None: on the next datagram)."""

    def send_to_station(self, data: bytes) -> None:
        self.sent += 1
        with contextlib.suppress(OSError):
            self.sside.sendto(data, self.station)

    def send_to_vehicles(self, data: bytes) -> None:
        for a in list(self.vehicles):
            self.sent += 1
            with contextlib.suppress(OSError):
                self.vside.sendto(data, a)

    def _run(self) -> None:
        import select

        io = self._io
        try:
            while not self._stop.is_set():
                token = io.begin()
                r, _, _ = select.select([self.vside, self.sside], [], [], io.read_timeout)
                now = self.clock.now()
                busy = bool(r)
                for s in r:
                    try:
                        data, addr = s.recvfrom(65536)
                    except OSError:
                        continue
                    if s is self.vside:
                        self.vehicles.add(addr)
                    self.relay(data, s is self.vside, now)
                sent = self.sent
                wake = self.tick(now)
                busy = busy or self.sent != sent
                io.end(token, busy, float("inf") if wake is None else wake)
        finally:
            io.close()

    sent = 0  # datagrams written

    def close(self) -> None:
        self._stop.set()
        if self._io is not None:
            self._io.close()
        self._thread.join(2.0)
        self.vside.close()
        self.sside.close()


class LossyRelay(UdpRelay):
    """A UDP radio stand-in between vehicles and a station: drops a fraction of packets in
    each direction and delays the rest. Vehicles send to ``relay.port``; the relay forwards to
    the station's ``udpin`` port and sends the station's packets to every vehicle it heard."""

    name = "lossy relay"
    poll = 0.005

    def __init__(
        self, station_port: int, drop: float = 0.2, delay: float = 0.1, seed: int = 0, clock=None
    ):
        import random

        super().__init__(station_port, clock)
        self.rng = random.Random(seed)
        self.drop, self.delay = drop, delay
        self.drop_to_vehicles: float | None = None  # station -> vehicles only, when set
        self.queue: list = []
        self.passed = self.dropped = 0
        self._n = 0
        self._start()

    def relay(self, data: bytes, to_station: bool, now: float) -> None:
        drop = self.drop
        if not to_station and self.drop_to_vehicles is not None:
            drop = self.drop_to_vehicles
        if self.rng.random() < drop:
            self.dropped += 1
            return
        self.passed += 1
        dests = [(self.sside, self.station)] if to_station else [
            (self.vside, a) for a in self.vehicles
        ]  # fmt: skip
        for sock, dest in dests:
            self._n += 1
            heapq.heappush(self.queue, (now + self.delay, self._n, sock, dest, data))

    def tick(self, now: float) -> float | None:
        while self.queue and self.queue[0][0] <= now:
            _, _, sock, dest, data = heapq.heappop(self.queue)
            self.sent += 1
            with contextlib.suppress(OSError):
                sock.sendto(data, dest)
        return self.queue[0][0] if self.queue else None
