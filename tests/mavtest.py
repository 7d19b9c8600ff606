"""Helpers for the MAVLink tests (tests/mavlink, tests/gcs, tests/sitl): free loopback ports, a
plain pymavlink ground station (independent of flocking.gcs.link) and UDP relays, all in
mission time on a clock. Importing it skips the test module without pymavlink."""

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


class _Locked:
    """A pymavlink codec whose ``*_send`` calls hold the station's connection lock."""

    def __init__(self, mav, lock):
        self._mav, self._lock = mav, lock

    def __getattr__(self, name):
        attr = getattr(self._mav, name)
        if not name.endswith("_send"):
            return attr

        def send(*args, **kwargs):
            with self._lock:
                return attr(*args, **kwargs)

        return send


class _LockedConn:
    """A pymavlink connection for the test's thread: writes and sends hold the station's lock
    (its I/O thread reads the same connection)."""

    def __init__(self, conn, lock):
        self._conn, self._lock = conn, lock

    @property
    def mav(self):
        return _Locked(self._conn.mav, self._lock)

    def write(self, data):
        with self._lock:
            return self._conn.write(data)

    def __getattr__(self, name):
        return getattr(self._conn, name)


class PlainStation:
    """A ground station written directly on pymavlink, one connection per URL, one I/O thread.

    It runs in mission time on ``clock`` (a :class:`~flocking.base.clock.LockstepClock` shared
    with the simulated vehicles in one process; a wall clock at ``scale`` when None): its I/O
    loop is one of the clock's I/O loops, sends a GCS heartbeat every simulated second while
    ``heartbeats`` is true, runs the :meth:`stream` callbacks at their rates, and remembers the
    latest message of each type per system. Timeouts (``seconds``) are wall seconds at the
    clock's nominal scale (``clock.from_wall``).
    """

    name = "plain station"
    poll = 0.002  # [s] wall, between reads on a wall clock

    def __init__(self, urls, scale: float = SCALE, sysid: int = 255, compid: int = 190, clock=None):
        import threading

        from flocking.base.clock import WallClock

        urls = [urls] if isinstance(urls, str) else urls
        self.clock = clock if clock is not None else WallClock(time_scale=scale)
        self.scale = self.clock.time_scale
        self._lock = threading.RLock()  # pymavlink connections are not thread-safe
        self._conns = [
            mavutil.mavlink_connection(u, source_system=sysid, source_component=compid)
            for u in urls
        ]
        self.conns = [_LockedConn(c, self._lock) for c in self._conns]
        self.route: dict[int, object] = {}
        self.latest: dict[tuple[int, str], object] = {}
        self.history: list = []
        self.heartbeats = True
        self._next_hb = -float("inf")
        self._streams: list = []  # [next time, period, fn]
        self._stop = threading.Event()
        self._io = self.clock.io(self.name, self.poll)
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()

    def close(self):
        self._stop.set()
        self._io.close()
        self._thread.join(2.0)
        for c in self._conns:
            c.close()

    def stream(self, fn, period: float) -> None:
        """Call ``fn()`` in the I/O thread every ``period`` [s] of mission time (to stream a
        message: it may send on the connections)."""
        with self._lock:
            self._streams.append([self.clock.now(), float(period), fn])
        self._io.kick()

    def _round(self) -> tuple[bool, float]:
        busy = False
        with self._lock:
            for c, locked in zip(self._conns, self.conns, strict=True):
                while True:
                    m = c.recv_msg()
                    if m is None:
                        break
                    busy = True
                    if m.get_type() == "BAD_DATA":
                        continue
                    s = m.get_srcSystem()
                    self.route.setdefault(s, locked)
                    self.latest[(s, m.get_type())] = m
                    self.history.append(m)
            now = self.clock.now()
            if self.heartbeats and now >= self._next_hb:
                for c in self._conns:
                    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_hb = now + 1.0
                busy = True
            wake = self._next_hb if self.heartbeats else float("inf")
            for entry in self._streams:
                if now >= entry[0]:
                    entry[0] = now + entry[1]
                    if entry[2]() is not False:
                        busy = True
                wake = min(wake, entry[0])
        return busy, wake

    def _run(self) -> None:
        io = self._io
        try:
            while not self._stop.is_set():
                token = io.begin()
                busy, wake = self._round()
                if busy:
                    self.clock.notify()
                elif io.read_timeout > 0:
                    time.sleep(io.read_timeout)
                io.end(token, busy, wake)
        finally:
            io.close()

    def pump(self, seconds: float = 0.0, until=None, what: str = "condition") -> bool:
        """Wait ``seconds`` (wall at the clock's scale) of mission time, or until ``until()``
        holds (an AssertionError naming ``what`` if it does not by then)."""
        deadline = self.clock.now() + self.clock.from_wall(seconds)
        if until is None:
            self.clock.sleep_until(deadline)
            return False
        if self.clock.wait_for(until, deadline):
            return True
        raise AssertionError(f"timed out waiting for {what}")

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
