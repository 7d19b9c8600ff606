"""Real ArduCopter SITL instances for the tests: start N, each in its own folder with its own
SYSID_THISMAV, instance number (TCP/UDP ports), home and station port; stop and clean them.

The binary is ArduPilot's copter firmware built for the ``sitl`` board (docs/ardupilot.md):
``$FLOCKING_ARDUCOPTER``, else ``../shared/ardupilot/arducopter`` beside the repository (for a
git worktree, beside its main checkout too). Its ``copter.parm`` (ArduPilot's default
parameters for the quad) is read from ``$FLOCKING_ARDUCOPTER_PARM`` or beside the binary.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from flocking.mavlink.mav import connect, mavlink

REPO = Path(__file__).resolve().parents[2]
ENV_BINARY = "FLOCKING_ARDUCOPTER"
ENV_PARM = "FLOCKING_ARDUCOPTER_PARM"
HOME = (47.3977, 8.5456, 488.0)  # [deg, deg, m]
EARTH_RADIUS = 6378137.0  # [m] (the WGS-84 equatorial radius ArduPilot's Location uses)
SPACING = 2.0  # [m] between homes, along East
#: --speedup of the tests: six instances and the station held 3.00 (load ~14), 2.84 (load
#: ~20) on this 2-core machine (benchmarks/bench_ardupilot.py --speedups 2,3,4,
#: docs/results/ardupilot.md); the indoor test flies at INDOOR_SPEEDUP
SPEEDUP = 3.0
#: ArduCopter's visual odometry is unhealthy after 300 ms of its clock without a fix: the
#: station's fixes (10 Hz) keep that margin at a lower speed-up on a loaded machine
INDOOR_SPEEDUP = 2.0
STAGGER = 1.0  # [s] wall between starts (instances started together were seen to die)


def _roots() -> list[Path]:
    """The repository root and, for a git worktree, its main checkout's root."""
    roots = [REPO]
    dot_git = REPO / ".git"
    if dot_git.is_file():  # "gitdir: MAIN/.git/worktrees/NAME"
        text = dot_git.read_text().strip()
        if text.startswith("gitdir:"):
            gitdir = Path(text.split(":", 1)[1].strip())
            if gitdir.parent.name == "worktrees":
                roots.append(gitdir.parent.parent.parent)
    return roots


def find_binary() -> Path | None:
    """The ArduCopter SITL binary, or None."""
    env = os.environ.get(ENV_BINARY)
    if env:
        p = Path(env)
        return p if p.is_file() and os.access(p, os.X_OK) else None
    for root in _roots():
        p = root.parent / "shared" / "ardupilot" / "arducopter"
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


def find_defaults(binary: Path) -> Path | None:
    env = os.environ.get(ENV_PARM)
    p = Path(env) if env else binary.parent / "copter.parm"
    return p if p.is_file() else None


def skip_reason() -> str | None:
    """Why the ArduPilot tests cannot run here (None: they can)."""
    b = find_binary()
    if b is None:
        where = os.environ.get(ENV_BINARY) or str(REPO.parent / "shared/ardupilot/arducopter")
        return (
            f"no ArduCopter SITL binary ({where}); build one (docs/ardupilot.md) and set "
            f"{ENV_BINARY}"
        )
    if find_defaults(b) is None:
        return f"no copter.parm beside {b} (set {ENV_PARM})"
    return None


def home_of(k: int, base=HOME, spacing: float = SPACING) -> tuple[float, float, float]:
    """Home of instance ``k``: ``k * spacing`` [m] East of ``base`` (lat, lon [deg], alt [m])."""
    return home_at((k * spacing, 0.0), base)


def home_at(xy, base=HOME) -> tuple[float, float, float]:
    """The point ``xy = (east, north)`` [m] from ``base`` (lat, lon [deg], alt [m])."""
    lat, lon, alt = base
    dlat = math.degrees(xy[1] / EARTH_RADIUS)
    dlon = math.degrees(xy[0] / (EARTH_RADIUS * math.cos(math.radians(lat + 0.5 * dlat))))
    return lat + dlat, lon + dlon, alt


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_free(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _instance_free(i: int) -> bool:
    """Ports instance ``i`` binds: TCP 5760+10i (SERIAL0 unless redirected), 5762+10i,
    5763+10i (SERIAL1, SERIAL2), UDP 5501+10i (RC input)."""
    return all(_port_free(socket.SOCK_STREAM, 5760 + 10 * i + d) for d in (0, 2, 3)) and (
        _port_free(socket.SOCK_DGRAM, 5501 + 10 * i)
    )


@dataclass
class Instance:
    """One running ArduCopter SITL.

    Attributes
    ----------
    sysid : int
    instance : int, its ``-I`` number
    folder : Path, its current folder (eeprom.bin, logs/)
    port : int, the station's UDP port it sends to (``udpin:127.0.0.1:PORT``)
    home : (lat, lon, alt)
    proc : subprocess.Popen
    """

    sysid: int
    instance: int
    folder: Path
    port: int
    home: tuple[float, float, float]
    proc: subprocess.Popen
    log: Path = field(default=None)

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.port}"

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = 10.0) -> int | None:
        """SIGTERM to its own process id (it exits with 0), SIGKILL if it does not."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        return self.proc.returncode


def wait_heartbeat(port: int, sysid: int, timeout: float) -> bool:
    """Listen on UDP ``port`` until ``sysid``'s autopilot sends a heartbeat (then let go of
    the port, for the station)."""
    conn = connect(f"udpin:127.0.0.1:{port}", 254, 191)
    try:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if (
                msg is not None
                and msg.get_srcSystem() == sysid
                and msg.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
            ):
                return True
        return False
    finally:
        conn.close()


class ArduCopterFleet:
    """N ArduCopter SITL instances (system ids 1..N unless given), started one after another.

    Parameters
    ----------
    n : int
    speedup : float
        ``--speedup`` (ArduPilot's own clock, K times the wall clock when the CPU allows).
    shared_port : bool
        Every instance sends to one station port (one link); else one port each.
    params : dict name -> value
        Written into each instance's second defaults file (with SYSID_THISMAV).
    per_vehicle_params : dict sysid -> dict, more for single instances
    sysids : list of int, or None (1..n)
    homes : (n, 2) array_like or None
        Each home as (east, north) [m] from ``base_home``; None: ``spacing`` apart along East.
    """

    def __init__(
        self,
        n: int,
        speedup: float = SPEEDUP,
        shared_port: bool = False,
        params: dict[str, float] | None = None,
        per_vehicle_params: dict[int, dict[str, float]] | None = None,
        sysids: list[int] | None = None,
        base_home=HOME,
        spacing: float = SPACING,
        boot_timeout: float = 60.0,
        homes=None,
    ):
        reason = skip_reason()
        if reason is not None:
            raise FileNotFoundError(reason)
        self.binary = find_binary()
        self.defaults = find_defaults(self.binary)
        self.n = n
        self.speedup = float(speedup)
        self.shared_port = shared_port
        self.params = dict(params or {})
        self.per_vehicle_params = dict(per_vehicle_params or {})
        self.sysids = list(sysids) if sysids is not None else list(range(1, n + 1))
        self.base_home = base_home
        self.spacing = spacing
        self.boot_timeout = boot_timeout
        self.homes = None if homes is None else [tuple(map(float, h)) for h in homes]
        self.root = Path(tempfile.mkdtemp(prefix="flocking-arducopter-"))
        self.instances: list[Instance] = []

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> ArduCopterFleet:
        try:
            shared = free_udp_port() if self.shared_port else None
            used: set[int] = set()
            for k, sysid in enumerate(self.sysids):
                port = shared if shared is not None else free_udp_port()
                self.instances.append(self._start_one(k, sysid, port, used))
                if k + 1 < self.n:
                    time.sleep(STAGGER)
        except BaseException:
            self.stop()
            raise
        return self

    def _start_one(self, k: int, sysid: int, port: int, used: set[int]) -> Instance:
        for _ in range(5):  # another process may take the ports between probe and bind
            i = next(i for i in range(1, 200) if i not in used and _instance_free(i))
            used.add(i)
            inst = self._spawn(k, sysid, port, i)
            if wait_heartbeat(port, sysid, self.boot_timeout):
                return inst
            out = inst.log.read_text(errors="replace")[-400:] if inst.log.exists() else ""
            inst.stop()
            if "bind" not in out.lower():
                raise RuntimeError(
                    f"ArduCopter SITL sysid {sysid} (-I{i}): no heartbeat on UDP {port} after "
                    f"{self.boot_timeout:g} s; its output ends: {out!r}"
                )
        raise RuntimeError(f"ArduCopter SITL sysid {sysid}: no free instance number")

    def _spawn(self, k: int, sysid: int, port: int, i: int) -> Instance:
        folder = self.root / f"v{sysid}"
        folder.mkdir(parents=True, exist_ok=True)
        values = {"SYSID_THISMAV": sysid, **self.params, **self.per_vehicle_params.get(sysid, {})}
        (folder / "vehicle.parm").write_text(
            "".join(f"{name} {value:g}\n" for name, value in values.items())
        )
        home = (
            home_of(k, self.base_home, self.spacing)
            if self.homes is None
            else home_at(self.homes[k], self.base_home)
        )
        cmd = [
            str(self.binary),
            "--model", "+",
            "--speedup", f"{self.speedup:g}",
            "--defaults", f"{self.defaults},vehicle.parm",
            "-I", str(i),
            "--home", f"{home[0]:.8f},{home[1]:.8f},{home[2]:g},0",
            "--serial0", f"udpclient:127.0.0.1:{port}",
        ]  # fmt: skip
        log = folder / "sitl.out"
        with open(log, "wb") as out:
            proc = subprocess.Popen(
                cmd, cwd=folder, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
            )
        return Instance(sysid, i, folder, port, home, proc, log)

    def stop(self) -> list[int | None]:
        codes = [inst.stop() for inst in self.instances]
        shutil.rmtree(self.root, ignore_errors=True)
        return codes

    def __enter__(self) -> ArduCopterFleet:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def wait_ready(self, timeout: float = 120.0, prearm: bool = True) -> float:
        """Wait (wall seconds) until every instance has a position (it sends
        LOCAL_POSITION_NED only then: GPS lock, EKF using it, origin set) and reports its
        pre-arm checks passed (SYS_STATUS, MAV_SYS_STATUS_PREARM_CHECK healthy); returns the
        wall time it took (``prearm=False``: the position only). The listeners let go of the
        ports after, and the two streams asked for are stopped again."""
        t0 = time.monotonic()
        ports = sorted({inst.port for inst in self.instances})
        conns = {port: connect(f"udpin:127.0.0.1:{port}", 254, 191) for port in ports}
        streams = (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        passed: set[int] = set() if prearm else {i.sysid for i in self.instances}
        located: set[int] = set()
        asked: set[int] = set()
        everyone = {inst.sysid for inst in self.instances}
        bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK

        def ask(conn, sysid, interval_us):
            for mid in streams:
                conn.mav.command_long_send(
                    sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, interval_us,
                    0, 0, 0, 0, 0,
                )  # fmt: skip

        try:
            while not (passed >= everyone and located >= everyone):
                if time.monotonic() - t0 > timeout:
                    raise RuntimeError(
                        "ArduCopter SITL not ready to arm: no position "
                        f"{sorted(everyone - located)}, pre-arm failing {sorted(everyone - passed)}"
                    )
                for conn in conns.values():
                    msg = conn.recv_match(
                        type=["HEARTBEAT", "SYS_STATUS", "LOCAL_POSITION_NED"], timeout=0.05
                    )
                    if msg is None or msg.get_srcComponent() != mavlink.MAV_COMP_ID_AUTOPILOT1:
                        continue
                    sysid, kind = msg.get_srcSystem(), msg.get_type()
                    if kind == "HEARTBEAT" and sysid not in asked:
                        ask(conn, sysid, 5e5)
                        asked.add(sysid)
                    elif kind == "SYS_STATUS" and msg.onboard_control_sensors_health & bit:
                        passed.add(sysid)
                    elif kind == "LOCAL_POSITION_NED":
                        located.add(sysid)
            for conn in conns.values():  # back to nothing streamed, as after boot
                for sysid in everyone:
                    ask(conn, sysid, -1)
        finally:
            for conn in conns.values():
                conn.close()
        return time.monotonic() - t0

    # ------------------------------------------------------------------ queries
    def urls(self) -> list[str]:
        return [inst.url for inst in self.instances]

    def by_sysid(self, sysid: int) -> Instance:
        return next(inst for inst in self.instances if inst.sysid == sysid)


class TrueTrack:
    """SITL's true positions (SIM_STATE: the physics model's, not the EKF's) of every
    instance, read on each one's SERIAL1 (TCP 5762 + 10 I: a second link, so the station's
    own link carries only the station's traffic), at ``hz`` of ArduPilot's clock.

    ``samples[sysid]``: list of (wall time [s], lat [deg], lon [deg], alt [m]), the wall time
    when this process read it (late by however long the reader waited: under load a backlog
    of samples is read at once; :meth:`room_positions` gives each one's send time instead);
    ``sample_boot[sysid]``: its boot clock [s] (that of the SYSTEM_TIME just before it in the
    stream: SYSTEM_TIME comes at ``clock_hz``, so at most 1 / ``clock_hz`` s earlier);
    ``clock[sysid]``: list of (wall time read [s], boot clock [s]) of every SYSTEM_TIME;
    ``states[sysid]``: list of (wall time read [s], its boot clock [s], mode number, armed)
    at each of its heartbeats on that link; ``heard[sysid]``: (wall time read, boot clock)
    of each station heartbeat it routed on to that link. Every boot clock here is that of
    the SYSTEM_TIME just before the message in the stream: at most 1 / ``clock_hz`` s early,
    whatever the reader's delay.
    """

    def __init__(self, fleet: ArduCopterFleet, hz: float = 10.0, clock_hz: float = 25.0):
        import threading

        self.fleet = fleet
        self.hz = hz
        self.clock_hz = clock_hz
        self.samples: dict[int, list[tuple[float, float, float, float]]] = {
            inst.sysid: [] for inst in fleet.instances
        }
        self.sample_boot: dict[int, list[float]] = {inst.sysid: [] for inst in fleet.instances}
        self.clock: dict[int, list[tuple[float, float]]] = {
            inst.sysid: [] for inst in fleet.instances
        }
        self.states: dict[int, list[tuple[float, float, int, bool]]] = {
            inst.sysid: [] for inst in fleet.instances
        }
        self.boot: dict[int, tuple[float, float]] = {}  # sysid -> (wall, boot [s]) newest
        #: sysid -> (wall, its boot clock [s]) of every heartbeat of another system (the
        #: station's) it routed on to this link: what it heard of the station
        self.heard: dict[int, list[tuple[float, float]]] = {
            inst.sysid: [] for inst in fleet.instances
        }
        self._stop = threading.Event()
        self._threads = [
            threading.Thread(target=self._read, args=(inst,), daemon=True, name="simstate")
            for inst in fleet.instances
        ]

    def start(self) -> TrueTrack:
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5.0)

    def _read(self, inst: Instance) -> None:
        conn = connect(f"tcp:127.0.0.1:{5762 + 10 * inst.instance}", 253, 191)
        try:
            asked = 0.0
            got = self.samples[inst.sysid]
            while not self._stop.is_set():
                now = time.monotonic()
                if (not got or inst.sysid not in self.boot) and now - asked > 1.0:
                    for mid, hz in (
                        (mavlink.MAVLINK_MSG_ID_SIM_STATE, self.hz),
                        (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, self.clock_hz),
                    ):
                        conn.mav.command_long_send(
                            inst.sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                            mid, 1e6 / hz, 0, 0, 0, 0, 0,
                        )  # fmt: skip
                    asked = now
                msg = conn.recv_match(
                    type=["SIM_STATE", "SYSTEM_TIME", "HEARTBEAT"], blocking=True, timeout=0.2
                )
                if msg is None:
                    continue
                wall = time.monotonic()
                if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() != inst.sysid:
                    if inst.sysid in self.boot:  # the station's, routed on by ArduPilot
                        self.heard[inst.sysid].append((wall, self.boot[inst.sysid][1]))
                    continue
                if msg.get_srcSystem() != inst.sysid or msg.get_srcComponent() != 1:
                    continue
                kind = msg.get_type()
                if kind == "SIM_STATE":
                    if inst.sysid not in self.boot:
                        continue  # no boot clock to stamp it with yet
                    self.sample_boot[inst.sysid].append(self.boot[inst.sysid][1])
                    got.append((wall, msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt))
                elif kind == "SYSTEM_TIME":
                    self.boot[inst.sysid] = (wall, msg.time_boot_ms * 1e-3)
                    self.clock[inst.sysid].append(self.boot[inst.sysid])
                elif inst.sysid in self.boot:
                    armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    boot = self.boot[inst.sysid][1]
                    self.states[inst.sysid].append((wall, boot, msg.custom_mode, armed))
        finally:
            conn.close()

    def first_state(self, sysid: int, after_wall: float, test):
        """The first (wall, boot, mode, armed) after ``after_wall`` for which
        ``test(mode, armed)`` holds, or None."""
        for x in self.states[sysid]:
            if x[0] > after_wall and test(x[2], x[3]):
                return x
        return None

    def fleet_positions(self, room_origin, step: float = 0.05):
        """(wall times (k,), true room positions (k, n, 3) [m]) of every vehicle (fleet order)
        on one wall-time grid every ``step`` s, where all were sampled (linear
        interpolation of each one's SIM_STATE: their samples come at different instants)."""
        import numpy as np

        tracks = [self.room_positions(i.sysid, room_origin) for i in self.fleet.instances]
        lo = max(t[0] for t, _ in tracks)
        hi = min(t[-1] for t, _ in tracks)
        grid = np.arange(lo, hi, step)
        q = np.stack(
            [np.column_stack([np.interp(grid, t, x[:, c]) for c in range(3)]) for t, x in tracks],
            axis=1,
        )
        return grid, q

    def room_positions(self, sysid: int, room_origin, ground_alt: float | None = None):
        """(wall times (k,), room positions (k, 3) [m]) of ``sysid``: East/North of
        ``room_origin`` (room yaw 0), height above ``ground_alt`` [m] (default: its first
        sample's, on the ground). The times are when SITL sent each sample
        (:meth:`sent_wall`), not when this process read it."""
        import numpy as np

        from flocking.mavlink.frames import ne_offset

        n = min(len(self.samples[sysid]), len(self.sample_boot[sysid]))
        a = np.array(self.samples[sysid][:n], dtype=float).reshape(-1, 4)
        ne = ne_offset(np.asarray(room_origin, float)[None, :2], a[:, 1:3])
        ground = a[0, 3] if ground_alt is None else ground_alt
        q = np.column_stack([ne[:, 1], ne[:, 0], a[:, 3] - ground])
        return self.sent_wall(sysid, np.array(self.sample_boot[sysid][:n])), q

    def sent_wall(self, sysid: int, boot, window: float = 2.0):
        """Wall times [s] at which ``sysid``'s boot clock read ``boot`` (k,) [s].

        Each SYSTEM_TIME j was read at ``w_j``, no earlier than it was sent, and the boot clock
        runs at most ``speedup`` times the wall clock, so the send time of boot ``b`` is at most
        ``w_j - (b_j - b) / speedup`` for every later j: the least of these over the next
        ``window`` s of boot clock (the reads that waited least) is the estimate. A backlog
        read at once, which stamps many samples with one late wall time, does not move it (a
        stall shorter than ``window`` / ``speedup`` s of wall time). Where SITL runs slower than
        its speed-up the bound from a read d s of boot clock later is off by d times the
        shortfall: the nearest reads that did not wait decide.
        """
        import numpy as np

        c = np.array(self.clock[sysid], dtype=float).reshape(-1, 2)
        w, b = c[:, 0], c[:, 1]
        s = self.fleet.speedup
        u = w - b / s  # an upper bound of (send wall - boot / speedup) at each read
        boot = np.asarray(boot, dtype=float)
        lo = np.searchsorted(b, boot, side="left")
        hi = np.searchsorted(b, boot + window, side="right")
        out = np.empty(boot.shape)
        for k in range(boot.size):  # k samples, a few hundred: after the flight, not live
            j0, j1 = lo[k], max(hi[k], lo[k] + 1)
            out[k] = boot[k] / s + u[j0:j1].min() if j0 < b.size else boot[k] / s + u[-1]
        return out


def write_param(inst: Instance, name: str, value: float, timeout: float = 10.0) -> float:
    """Set REAL32-typed or integer parameter ``name`` of a running instance on its SERIAL1
    (ArduPilot's C-cast encoding: the value as a float), until it echoes ``value``."""
    conn = connect(f"tcp:127.0.0.1:{5762 + 10 * inst.instance}", 253, 192)
    try:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            conn.mav.param_set_send(
                inst.sysid, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32
            )
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name and msg.param_value == float(value):
                return float(msg.param_value)
        raise RuntimeError(f"vehicle {inst.sysid}: {name} not set to {value:g}")
    finally:
        conn.close()


def wait_prearm(inst: Instance, healthy: bool, timeout: float = 20.0) -> None:
    """Until the instance's SYS_STATUS (on SERIAL1) says its pre-arm checks pass
    (``healthy``) or fail."""
    conn = connect(f"tcp:127.0.0.1:{5762 + 10 * inst.instance}", 253, 192)
    bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    try:
        end = time.monotonic() + timeout
        asked = 0.0
        while time.monotonic() < end:
            if time.monotonic() - asked > 1.0:
                conn.mav.command_long_send(
                    inst.sysid, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                    mavlink.MAVLINK_MSG_ID_SYS_STATUS, 2e5, 0, 0, 0, 0, 0,
                )  # fmt: skip
                asked = time.monotonic()
            msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=0.5)
            if msg is not None and bool(msg.onboard_control_sensors_health & bit) == healthy:
                return
        raise RuntimeError(
            f"vehicle {inst.sysid}: pre-arm checks not {'passing' if healthy else 'failing'}"
        )
    finally:
        conn.close()


def read_param(inst: Instance, name: str, timeout: float = 10.0) -> float | None:
    """Parameter ``name`` of a running instance, read on its SERIAL1 (TCP 5762 + 10 I; one
    client at a time: not while a TrueTrack reads it), or None when it has no such parameter
    (no PARAM_VALUE)."""
    conn = connect(f"tcp:127.0.0.1:{5762 + 10 * inst.instance}", 253, 192)
    try:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            conn.mav.param_request_read_send(inst.sysid, 1, name.encode(), -1)
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name:
                return float(msg.param_value)
        return None
    finally:
        conn.close()


def message_id(datagram: bytes) -> int | None:
    """The message id of a datagram's (first) MAVLink frame, or None if it is not one
    (MAVLink 2: magic 0xFD, a 24-bit id in bytes 7-9; MAVLink 1: 0xFE, byte 5)."""
    if len(datagram) >= 10 and datagram[0] == 0xFD:
        return datagram[7] | datagram[8] << 8 | datagram[9] << 16
    if len(datagram) >= 6 and datagram[0] == 0xFE:
        return datagram[5]
    return None


class CutRelay:
    """A UDP relay the test can cut: the vehicle sends to ``vehicle_port`` (the port it was
    started with), the station listens on :attr:`station_port`; ``cut = True`` drops every
    datagram both ways (a radio out of range); :meth:`drop_setpoints` drops the station's
    SET_POSITION_TARGET_LOCAL_NED for a while (a gap in its setpoint stream: a stall of its
    sender), its heartbeats and everything else still passing."""

    def __init__(self, vehicle_port: int):
        import threading

        self.vside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vside.bind(("127.0.0.1", vehicle_port))
        self.sside = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sside.bind(("127.0.0.1", 0))
        self.station_port = free_udp_port()
        self.cut = False
        self.cut_at: float | None = None  # wall time of the cut
        #: wall times between which the station's setpoints are dropped
        self.no_setpoints: tuple[float, float] | None = None
        self._vehicle = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cut relay", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.station_port}"

    def cut_now(self) -> None:
        self.cut_at = time.monotonic()
        self.cut = True

    def drop_setpoints(self, seconds: float, start: float | None = None) -> None:
        """Drop the station's SET_POSITION_TARGET_LOCAL_NED for ``seconds`` of wall time from
        ``start`` (a wall time, default now); its other messages and the vehicle's pass."""
        start = time.monotonic() if start is None else start
        self.no_setpoints = (start, start + seconds)

    def _run(self) -> None:
        import select

        while not self._stop.is_set():
            ready, _, _ = select.select([self.vside, self.sside], [], [], 0.05)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if self.cut:
                    continue
                gap = self.no_setpoints
                if (
                    s is not self.vside
                    and gap
                    and gap[0] <= time.monotonic() < gap[1]
                    and message_id(data) == mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED
                ):
                    continue
                try:
                    if s is self.vside:
                        self._vehicle = addr
                        self.sside.sendto(data, ("127.0.0.1", self.station_port))
                    elif self._vehicle is not None:
                        self.vside.sendto(data, self._vehicle)
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.vside.close()
        self.sside.close()
