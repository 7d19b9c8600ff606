"""``flocking sitl``: simulated ArduCopter-compatible vehicles for a ground station to fly.

Wire into the CLI with ``sitl_cli.add_parser(subparsers)``; pymavlink is imported only when
the command runs, so the CLI works without the ``mavlink`` extra.
"""

from __future__ import annotations

import argparse
import math
import time

from flocking.base.cli_args import integer, number, numbers
from flocking.base.clock import Clock, WallClock
from flocking.mavlink.urls import CONNECT_TIMEOUT
from flocking.sitl.camera_options import add_camera_options, camera_video, camera_words

#: bounds of the options (the help states them; a value outside is refused, exit 2)
MAX_SYSID = 255  # MAVLink system ids are one byte; 0 is broadcast
MAX_TIME_SCALE = 100.0  # simulated seconds per wall second: beyond it the physics slips
MAX_LENGTH = 1e6  # [m] spacing, grid position
MAX_DURATION = 1e9  # [s] mission: --duration
MAX_WALL = 1e9  # [s] wall: --status-every
MAX_WSN_RATE = 1000.0  # [Hz]
MAX_WSN_SIGMA = 100.0  # [m]
PARAM_RANGE = {  # MAV_PARAM_TYPE -> the values a parameter of that type can hold
    "INT8": (-128, 127),
    "INT16": (-32768, 32767),
    "REAL32": (-3.4e38, 3.4e38),
}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``flocking sitl`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser(
        "sitl",
        help="simulated ArduCopter-compatible vehicles behind MAVLink 2 endpoints",
        description=(
            "Run N simulated ArduCopters in this process. Each connects to the ground station "
            "as a vehicle does: all to one shared port (default) or one port each "
            "(--port-each). Ctrl-C stops them. A bad option is refused before anything "
            "starts (exit 2); a URL that cannot be opened (a port in use, an unknown host, a "
            f"TCP connection refused or unanswered within {CONNECT_TIMEOUT:g} s) exits 1."
        ),
    )
    p.add_argument(
        "--count",
        type=integer(1, MAX_SYSID),
        default=1,
        help=f"number of vehicles, 1..{MAX_SYSID}; with --sysid the ids must stay <= "
        f"{MAX_SYSID} (default 1)",
    )
    p.add_argument(
        "--connect",
        default="udpout:127.0.0.1:14550",
        metavar="URL",
        help="where the vehicles connect, as pymavlink spells it: udpout:HOST:PORT (send to a "
        "station listening there), udpin:HOST:PORT (listen), tcpin:HOST:PORT; PORT in "
        "1..65535 (default udpout:127.0.0.1:14550, shared by all vehicles)",
    )
    p.add_argument(
        "--port-each",
        action="store_true",
        help="vehicle i uses the URL's port + i (the last port must be <= 65535)",
    )
    p.add_argument(
        "--sysid",
        type=integer(1, MAX_SYSID),
        default=1,
        help=f"first system id, 1..{MAX_SYSID} (default 1)",
    )
    p.add_argument(
        "--time-scale",
        type=number(0.0, MAX_TIME_SCALE, lo_open=True),
        default=1.0,
        help=f"simulated seconds per wall second, in (0, {MAX_TIME_SCALE:g}] (default 1; rates "
        "and timeouts are simulated)",
    )
    p.add_argument(
        "--spacing",
        type=number(0.0, MAX_LENGTH, lo_open=True),
        default=1.5,
        help=f"[m] between vehicles on the ground grid, in (0, {MAX_LENGTH:g}] (default 1.5)",
    )
    p.add_argument(
        "--grid-at",
        type=numbers(2, "X,Y", -MAX_LENGTH, MAX_LENGTH),
        default=(0.0, 0.0),
        metavar="X,Y",
        help="[m] room position of the first vehicle of the ground grid, each in "
        f"[-{MAX_LENGTH:g}, {MAX_LENGTH:g}] (default 0,0)",
    )
    p.add_argument(
        "--grid-columns",
        type=integer(1, MAX_SYSID),
        default=3,
        metavar="N",
        help=f"vehicles per row of the ground grid (along x; rows along y), 1..{MAX_SYSID} "
        "(default 3; 1: one line along y)",
    )
    p.add_argument(
        "--wsn",
        metavar="LAYOUT",
        help="a room WSN (a built-in 3D layout: paper-room, box; or a layout .toml, a regular "
        "file of at most 4 MB): every "
        "vehicle sends the ranges its reference nodes measure, as DEBUG_FLOAT_ARRAY "
        '"WSN" (id 350), for a station that estimates positions (localization.enabled); the '
        "vehicles boot with VISO_TYPE=1 (configured for the station's fixes: ArduPilot reads "
        "VISO_TYPE at boot only; --param VISO_TYPE=0 boots them without)",
    )
    p.add_argument(
        "--wsn-sigma",
        type=number(0.0, MAX_WSN_SIGMA, lo_open=True),
        default=None,
        metavar="M",
        help=f"[m] range noise of every node, in (0, {MAX_WSN_SIGMA:g}] (default: the "
        "layout's, 0.1 for the built-ins)",
    )
    p.add_argument(
        "--wsn-rate",
        type=number(0.0, MAX_WSN_RATE, lo_open=True),
        default=10.0,
        metavar="HZ",
        help=f"broadcasts per simulated second, in (0, {MAX_WSN_RATE:g}], until the station "
        "sets its own rate (default 10)",
    )
    p.add_argument(
        "--wsn-seed",
        type=integer(0, 2**63 - 1),
        default=0,
        help="seed of the ranging noise, >= 0 (default 0)",
    )
    p.add_argument(
        "--origin",
        type=_origin,
        metavar="LAT,LON,ALT",
        help="a configured EKF origin (as with GPS): LAT in [-90, 90], LON in [-180, 180] "
        "[deg], ALT in [-1000, 100000] [m]. Default: none, as indoors: the station "
        "must send SET_GPS_GLOBAL_ORIGIN before GUIDED",
    )
    p.add_argument(
        "--room-yaw",
        type=number(-360.0, 360.0),
        default=0.0,
        metavar="DEG",
        help="angle from East to the room's x-axis, counter-clockwise, in [-360, 360] (default 0)",
    )
    p.add_argument(
        "--param",
        action="append",
        type=_param,
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter on every vehicle at boot, e.g. FS_GCS_ENABLE=5 (repeatable; a "
        "parameter the simulated vehicles keep, a value its type holds; VISO_TYPE takes "
        "effect at boot only, as in ArduPilot)",
    )
    p.add_argument(
        "--signing-key-file",
        metavar="PATH",
        help="start with this fleet signing key (a regular file of at most 4 kB, UTF-8: 64 "
        "hex digits, or a passphrase as MAVProxy hashes it; not empty); otherwise vehicles "
        "accept SETUP_SIGNING while disarmed",
    )
    add_camera_options(p)
    p.add_argument(
        "--plant",
        choices=["auto", "quad", "point"],
        default="auto",
        help="vehicle model: the quadrotor cascade (quad), the point-mass stand-in (point), "
        "or quad when flocking.quad is available (auto)",
    )
    p.add_argument(
        "--duration",
        type=number(0.0, MAX_DURATION, lo_open=True),
        default=None,
        help=f"stop after this many mission seconds, in (0, {MAX_DURATION:g}] (default: until "
        "Ctrl-C); mission time runs at --time-scale: --duration 60 --time-scale 5 stops after "
        "12 wall seconds",
    )
    p.add_argument(
        "--status-every",
        type=number(0.0, MAX_WALL),
        default=2.0,
        metavar="S",
        help=f"wall seconds between status lines, in [0, {MAX_WALL:g}] (0: none; default 2)",
    )
    p.set_defaults(func=run)
    return p


def _origin(text: str) -> tuple[float, float, float]:
    lat, lon, alt = numbers(3, "LAT,LON,ALT")(text)
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -1000 <= alt <= 1e5):
        raise argparse.ArgumentTypeError(
            f"LAT in [-90, 90], LON in [-180, 180] [deg], ALT in [-1000, 100000] [m], got {text!r}"
        )
    return (lat, lon, alt)


def _param(item: str) -> tuple[str, float]:
    """One ``--param NAME=VALUE``: a parameter the vehicles keep, a value its type holds."""
    from flocking.sitl.param_store import DEFAULTS, INT8, INT16

    name, sep, value = item.partition("=")
    name = name.strip().upper()
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"NAME=VALUE, got {item!r}")
    if name not in DEFAULTS:
        raise argparse.ArgumentTypeError(
            f"{name!r} is not a parameter of the simulated vehicles ({', '.join(DEFAULTS)})"
        )
    kind = {INT8: "INT8", INT16: "INT16"}.get(DEFAULTS[name][1], "REAL32")
    lo, hi = PARAM_RANGE[kind]
    try:
        v = float(value)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and lo <= v <= hi) or (kind != "REAL32" and v != round(v)):
        what = "an integer" if kind != "REAL32" else "a number"
        raise argparse.ArgumentTypeError(
            f"{name} is {kind}: {what} in [{lo:g}, {hi:g}], got {value.strip()!r}"
        )
    return name, v


def check_options(args) -> tuple[list[str] | str, object, object]:
    """The cross-option checks of ``flocking sitl`` and the files it reads, before anything
    starts: the URLs (one per vehicle or one shared), the signing key, the WSN.

    Raises
    ------
    UsageError
    """
    from flocking.base.errors import UsageError
    from flocking.mavlink.urls import PORT_MAX, parse_url

    last = args.sysid + args.count - 1
    if last > MAX_SYSID:
        raise UsageError(
            "--sysid/--count",
            f"system ids {args.sysid}..{last} pass {MAX_SYSID}; a MAVLink system id is "
            f"1..{MAX_SYSID} (lower --sysid or --count)",
        )
    url = parse_url(args.connect, "--connect")
    if args.port_each:
        if url is None:
            raise UsageError("--port-each", "needs a network URL (HOST:PORT), not a device")
        if url.port + args.count - 1 > PORT_MAX:
            raise UsageError(
                "--port-each",
                f"ports {url.port}..{url.port + args.count - 1} pass {PORT_MAX} (lower the "
                "port of --connect or --count)",
            )
        urls = [f"{url.kind}:{url.host}:{url.port + i}" for i in range(args.count)]
    else:
        if url is not None and url.listens and args.count > 1:
            raise UsageError(
                "--connect",
                f"{args.connect!r}: vehicles cannot share a listening port (udpin:/tcpin:); "
                "give --port-each, or let them connect out to the station (udpout:)",
            )
        urls = args.connect
    key = None
    if args.signing_key_file is not None:
        from flocking.mavlink.signing import SecretKey

        key = SecretKey.from_file(
            args.signing_key_file, f"--signing-key-file {args.signing_key_file}"
        )
    wsn = None
    if args.wsn is not None:
        try:
            wsn = wsn_config(args.wsn, args.wsn_sigma, args.wsn_rate, args.wsn_seed)
        except ValueError as exc:
            raise UsageError(f"--wsn {args.wsn}", str(exc)) from None
    elif args.wsn_sigma is not None:
        raise UsageError("--wsn-sigma", "needs --wsn")
    return urls, key, wsn


def make_plant(choice: str):
    """The vehicle model named by ``--plant``."""
    from flocking.quad.vehicle_plant import PointMassPlant

    if choice == "point":
        return PointMassPlant(), "point-mass stand-in"
    try:
        from flocking.sitl.quad_plant import QuadPlant

        return QuadPlant(), "quadrotor cascade (flocking.quad)"
    except ImportError:
        if choice == "quad":
            raise SystemExit("flocking sitl: flocking.quad is not available") from None
        return PointMassPlant(), "point-mass stand-in (flocking.quad not available)"


def vehicle_status_lines(fleet) -> list[str]:
    """One line per vehicle of the :class:`SimFleet`: sysid, mode, armed, room position [m]."""
    snap = fleet.snapshot()
    lines = []
    for i, ap in enumerate(fleet.autopilots):
        x, y, z = snap.q[i]
        armed = "ARMED   " if snap.armed[i] else "disarmed"
        lines.append(
            f"  sysid {ap.sysid:3d}  {snap.mode[i]:9s} {armed}"
            f"  room x {x:6.2f} y {y:6.2f} z {z:5.2f} m"
        )
    return lines


def wsn_config(spec: str, sigma: float | None, rate: float, seed: int):
    """The ``--wsn`` options as a :class:`~flocking.mavlink.wsn_ranges.WsnConfig` (ValueError on
    bad values: LayoutError is one)."""
    from flocking.localization.io import resolve_layout
    from flocking.mavlink.wsn_ranges import WsnConfig

    layout = resolve_layout(spec)
    if layout.dim != 3:
        raise ValueError(f"layout {layout.name} is {layout.dim}D; the vehicles fly in 3D")
    if sigma is not None:
        layout = layout.with_sigma(sigma)
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"--wsn-rate must be > 0, got {rate:g}")
    return WsnConfig(layout, rate, seed=seed)


def _wsn_words(wsn) -> str:
    if wsn is None:
        return "no WSN, "
    sig = sorted({n.sigma for n in wsn.layout.nodes})
    return (
        f"WSN {wsn.layout.name} ({len(wsn.layout.nodes)} nodes, sigma "
        f"{'/'.join(f'{x:g}' for x in sig)} m, {wsn.rate:g} Hz), "
    )


def run(args, clock: Clock | None = None) -> int:
    """Run ``flocking sitl``: start the simulated fleet, print its status, stop on Ctrl-C or
    after ``--duration`` mission seconds.

    Every option is checked before anything starts (a bad one raises a user error: exit 2;
    a URL that cannot be opened raises :class:`~flocking.base.errors.Unavailable`: exit 1).
    A fault in a vehicle's thread (physics or I/O): that vehicle lands (or disarms on the
    ground) at once, every other one after it, then the fleet stops and the fault is raised
    (:class:`~flocking.base.errors.ThreadFault`: one line, exit 1).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.
    clock : Clock or None
        The mission clock of the fleet and of ``--duration`` (the status lines come every
        ``clock.from_wall(--status-every)`` of it); a :class:`~flocking.base.clock.WallClock`
        at ``--time-scale`` when None (the station is another process).

    Returns
    -------
    int
        The exit code: 0.
    """
    from flocking.base.errors import UsageError

    try:
        from flocking.mavlink.frames import RoomFrame
        from flocking.sitl.sim_vehicle import SimFleet, grid_positions
    except ImportError as exc:
        raise UsageError(
            "flocking sitl", f"needs pymavlink (pip install 'flocking[mavlink]'): {exc}"
        ) from None
    urls, key, wsn = check_options(args)
    video = camera_video(args, list(range(args.sysid, args.sysid + args.count)))
    plant, plant_name = make_plant(args.plant)
    gx, gy = args.grid_at
    if clock is None:
        clock = WallClock(args.time_scale)  # a station in another process: the wall clock
    fleet = SimFleet(
        urls,
        count=args.count,
        sysids=range(args.sysid, args.sysid + args.count),
        positions=grid_positions(args.count, args.spacing, args.grid_columns) + [gx, gy, 0.0],
        plant=plant,
        clock=clock,
        room=RoomFrame(yaw=math.radians(args.room_yaw)),
        origin=args.origin,
        params=dict(args.param),
        key=key,
        wsn=wsn,
        video=video,
    )
    where = ", ".join(urls) if isinstance(urls, list) else f"{urls} (shared)"
    print(
        f"flocking sitl: {args.count} simulated ArduCopter(s), sysid {args.sysid}.."
        f"{args.sysid + args.count - 1}, {plant_name}, time x{args.time_scale:g}, "
        f"signing {'on' if key else 'off (SETUP_SIGNING accepted while disarmed)'}, "
        f"{_wsn_words(wsn)}{camera_words(video)}"
        f"connecting to {where}",
        flush=True,
    )
    with clock.participant("flocking sitl"):
        fleet.start()
        wall0 = time.monotonic()
        fault = None
        try:
            fault = _serve(fleet, clock, args.duration, args.status_every)
        except KeyboardInterrupt:
            pass
        finally:
            if fault is not None:
                fault.outcome = land_after_fault(fleet)
            fleet.stop()
            wall = time.monotonic() - wall0
            print(
                f"flocking sitl: stopped at t = {fleet.now():.1f} s simulated after {wall:.1f} s "
                f"wall (x{fleet.now() / max(wall, 1e-9):.1f} achieved)",
                flush=True,
            )
    if fault is not None:
        raise fault  # one line, exit 1 (flocking.cli)
    return 0


def _serve(fleet, clock: Clock, duration: float | None, status_every: float):
    """Print the status every ``clock.from_wall(status_every)`` [s mission] until
    ``duration`` [s mission] has passed on ``clock`` (None: until Ctrl-C) or a thread of the
    fleet has faulted; returns the fault (:attr:`SimFleet.faults`' first), or None."""
    t0 = clock.now()
    end = math.inf if duration is None else t0 + duration
    every = clock.from_wall(status_every)
    next_status = t0 if status_every else math.inf
    poll = clock.from_wall(0.05)  # [s mission] the longest wait between two checks
    while clock.now() < end:
        fault = fleet.faults.first
        if fault is not None:
            return fault
        if clock.now() >= next_status:
            print(f"t = {fleet.now():7.1f} s (simulated)", flush=True)
            print("\n".join(vehicle_status_lines(fleet)), flush=True)
            next_status += every
        wake = min(end, next_status, clock.now() + poll)
        clock.wait_for(lambda: fleet.faults.first is not None, wake)
    return None


def land_after_fault(fleet) -> str:
    """After a fault of one of ``fleet``'s threads, before the program ends: every vehicle
    lands (or disarms on the ground) as the faulted one does; wait, on the fleet's clock, until
    all are disarmed, within :meth:`~flocking.sitl.sim_vehicle.SimFleet.landing_time` (or
    until the physics stops). Returns what came of it, for the error line."""
    fleet.fault_failsafe(None, "flocking sitl stops")
    clock = fleet.clock
    deadline = clock.now() + fleet.landing_time()
    clock.wait_for(lambda: fleet.all_disarmed() or fleet.physics_stopped, deadline)
    up = [ap.sysid for ap in fleet.autopilots if ap.armed]
    if fleet.physics_stopped:
        return "the physics could not go on: every vehicle's motors stopped where it was"
    if up:
        return f"vehicles {up} still armed after the landing time"
    return "every vehicle landed and disarmed"
