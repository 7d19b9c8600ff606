"""``flocking sitl``: simulated ArduCopter-compatible vehicles for a ground station to fly.

Wire into the CLI with ``sitl_cli.add_parser(subparsers)``; pymavlink is imported only when
the command runs, so the CLI works without the ``mavlink`` extra.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from flocking.base.clock import WallClock


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``flocking sitl`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser(
        "sitl",
        help="simulated ArduCopter-compatible vehicles behind MAVLink 2 endpoints",
        description=(
            "Run N simulated ArduCopters in this process. Each connects to the ground station "
            "as a vehicle does: all to one shared port (default) or one port each "
            "(--port-each). Ctrl-C stops them."
        ),
    )
    p.add_argument("--count", type=int, default=1, help="number of vehicles (default 1)")
    p.add_argument(
        "--connect",
        default="udpout:127.0.0.1:14550",
        metavar="URL",
        help="where the vehicles connect, as pymavlink spells it: udpout:HOST:PORT (send to a "
        "station listening there), udpin:HOST:PORT (listen), tcpin:HOST:PORT "
        "(default udpout:127.0.0.1:14550, shared by all vehicles)",
    )
    p.add_argument("--port-each", action="store_true", help="vehicle i uses the URL's port + i")
    p.add_argument("--sysid", type=int, default=1, help="first system id (default 1)")
    p.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="simulated seconds per wall second (default 1; rates and timeouts are simulated)",
    )
    p.add_argument(
        "--spacing", type=float, default=1.5, help="[m] between vehicles on the ground grid"
    )
    p.add_argument(
        "--grid-at",
        default="0,0",
        metavar="X,Y",
        help="[m] room position of the first vehicle of the ground grid (default 0,0)",
    )
    p.add_argument(
        "--wsn",
        metavar="LAYOUT",
        help="a room WSN (a built-in 3D layout: paper-room, box; or a layout .toml): every "
        "vehicle sends the ranges its reference nodes measure, as DEBUG_FLOAT_ARRAY "
        '"WSN" (id 350), for a station that estimates positions (localization.enabled); the '
        "vehicles boot with VISO_TYPE=1 (configured for the station's fixes: ArduPilot reads "
        "VISO_TYPE at boot only; --param VISO_TYPE=0 boots them without)",
    )
    p.add_argument(
        "--wsn-sigma",
        type=float,
        default=None,
        metavar="M",
        help="[m] range noise of every node (default: the layout's, 0.1 for the built-ins)",
    )
    p.add_argument(
        "--wsn-rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="broadcasts per simulated second until the station sets its own rate (default 10)",
    )
    p.add_argument("--wsn-seed", type=int, default=0, help="seed of the ranging noise (default 0)")
    p.add_argument(
        "--origin",
        metavar="LAT,LON,ALT",
        help="a configured EKF origin (as with GPS). Default: none, as indoors: the station "
        "must send SET_GPS_GLOBAL_ORIGIN before GUIDED",
    )
    p.add_argument(
        "--room-yaw",
        type=float,
        default=0.0,
        metavar="DEG",
        help="angle from East to the room's x-axis, counter-clockwise (default 0)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter on every vehicle at boot, e.g. FS_GCS_ENABLE=5 (repeatable; "
        "VISO_TYPE takes effect at boot only, as in ArduPilot)",
    )
    p.add_argument(
        "--signing-key-file",
        metavar="PATH",
        help="start with this fleet signing key (64 hex digits, or a passphrase as MAVProxy "
        "hashes it); otherwise vehicles accept SETUP_SIGNING while disarmed",
    )
    p.add_argument(
        "--plant",
        choices=["auto", "quad", "point"],
        default="auto",
        help="vehicle model: the quadrotor cascade (quad), the point-mass stand-in (point), "
        "or quad when flocking.quad is available (auto)",
    )
    p.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    p.add_argument(
        "--status-every",
        type=float,
        default=2.0,
        metavar="S",
        help="wall seconds between status lines (0: none)",
    )
    p.set_defaults(func=run)
    return p


def _params(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"flocking sitl: --param wants NAME=VALUE, got {item!r}")
        out[name.strip().upper()] = float(value)
    return out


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
        x, y, z = snap.p[i]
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


def run(args) -> int:
    """Run ``flocking sitl``: start the simulated fleet, print its status, stop on Ctrl-C.

    Returns
    -------
    int
        The exit code: 0, 1 (the physics stopped on an error), 2 (bad option or no pymavlink).
    """
    try:
        from flocking.mavlink.frames import RoomFrame
        from flocking.mavlink.signing import SecretKey
        from flocking.sitl.sim_vehicle import SimFleet, grid_positions, port_each
    except ImportError as exc:
        print(
            f"flocking sitl: needs pymavlink (pip install 'flocking[mavlink]'): {exc}",
            file=sys.stderr,
        )
        return 2
    origin = None
    if args.origin:
        try:
            lat, lon, alt = (float(v) for v in args.origin.split(","))
        except ValueError:
            print("flocking sitl: --origin wants LAT,LON,ALT", file=sys.stderr)
            return 2
        origin = (lat, lon, alt)
    try:
        gx, gy = (float(v) for v in args.grid_at.split(","))
    except ValueError:
        print("flocking sitl: --grid-at wants X,Y", file=sys.stderr)
        return 2
    wsn = None
    if args.wsn:
        try:
            wsn = wsn_config(args.wsn, args.wsn_sigma, args.wsn_rate, args.wsn_seed)
        except ValueError as exc:
            print(f"flocking sitl: --wsn: {exc}", file=sys.stderr)
            return 2
    urls = port_each(args.connect, args.count) if args.port_each else args.connect
    key = SecretKey.from_file(args.signing_key_file) if args.signing_key_file else None
    plant, plant_name = make_plant(args.plant)
    try:
        fleet = SimFleet(
            urls,
            count=args.count,
            sysids=range(args.sysid, args.sysid + args.count),
            positions=grid_positions(args.count, args.spacing) + [gx, gy, 0.0],
            plant=plant,
            clock=WallClock(args.time_scale),  # a station in another process: the wall clock
            room=RoomFrame(yaw=math.radians(args.room_yaw)),
            origin=origin,
            params=_params(args.param),
            key=key,
            wsn=wsn,
        )
    except (ValueError, KeyError, OSError) as exc:
        print(f"flocking sitl: {exc}", file=sys.stderr)
        return 2
    where = ", ".join(urls) if isinstance(urls, list) else f"{urls} (shared)"
    print(
        f"flocking sitl: {args.count} simulated ArduCopter(s), sysid {args.sysid}.."
        f"{args.sysid + args.count - 1}, {plant_name}, time x{args.time_scale:g}, "
        f"signing {'on' if key else 'off (SETUP_SIGNING accepted while disarmed)'}, "
        f"{_wsn_words(wsn)}"
        f"connecting to {where}",
        flush=True,
    )
    fleet.start()
    t0 = time.monotonic()
    next_status = t0
    try:
        while args.duration is None or time.monotonic() - t0 < args.duration:
            if fleet.error is not None:
                print(f"flocking sitl: physics stopped: {fleet.error}", file=sys.stderr)
                return 1
            if args.status_every and time.monotonic() >= next_status:
                print(f"t = {fleet.now():7.1f} s (simulated)", flush=True)
                print("\n".join(vehicle_status_lines(fleet)), flush=True)
                next_status += args.status_every
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        fleet.stop()
        wall = time.monotonic() - t0
        print(
            f"flocking sitl: stopped at t = {fleet.now():.1f} s simulated after {wall:.1f} s "
            f"wall (x{fleet.now() / max(wall, 1e-9):.1f} achieved)",
            flush=True,
        )
    return 0
