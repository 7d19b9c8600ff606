"""``flocking gcs``: fly a formation mission on ArduCopter vehicles over MAVLink.

Wire into the CLI with ``gcs_cli.add_parser(subparsers)``; pymavlink is imported only when the
command runs.
"""

from __future__ import annotations

import argparse
import json
import sys

SHOWN = ("time_to_formation", "formation_rms_final", "min_separation", "max_tilt_deg")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``flocking gcs`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser(
        "gcs",
        help="ground station: fly a formation mission on ArduCopters over MAVLink",
        description=(
            "Connect to the mission's [[vehicle]]s, check them (failsafe, ids, position, "
            "radio budget), take off, fly the formation mission, land, and write a run folder "
            "(trajectory.npz, metrics.json, flight.png, flight.tlog). Ctrl-C lands every "
            "vehicle; so does a fault in one of the station's own threads (exit 1, one line "
            "naming the thread; fault.json in the folder). Try it on "
            "`flocking sitl --count 6` with the built-in mission six-sitl."
        ),
    )
    p.add_argument("mission", nargs="?", help="a mission file or a built-in name (--list)")
    p.add_argument("--out", help="output folder")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a value, e.g. --set station.time_scale=4 --set station.on_loss=land",
    )
    p.add_argument("--list", action="store_true", help="list the built-in missions")
    p.set_defaults(func=run, plots=True)
    return p


def run(args) -> int:
    """Run ``flocking gcs``: load the mission, fly it, write the run folder, print the metrics.

    Returns
    -------
    int
        The exit code: 0, 1 (the flight failed or a vehicle was lost); bad input raises a user
        error, which the CLI turns into exit 2; a station thread's fault raises
        :class:`~flocking.base.errors.ThreadFault` after the landing (exit 1).
    """
    from flocking.base.errors import UsageError, error_line

    try:
        from flocking.gcs.mission_file import builtin_missions, load_mission
    except ImportError as exc:
        raise UsageError(
            "flocking gcs", f"needs pymavlink (pip install 'flocking[mavlink]'): {exc}"
        ) from None
    if args.list or args.mission is None:
        for name in builtin_missions():
            print(name)
        return 0
    if not args.out:
        raise UsageError("--out", "an output folder is required")
    mission = load_mission(args.mission, args.set)
    from flocking.formation.fleet import FleetError
    from flocking.gcs.station import fly_mission, mission_clock
    from flocking.runs.io import jsonable

    try:
        # real vehicles (or flocking sitl in another process): the wall clock, scaled, or
        # one that keeps pace with the vehicles' (station.clock)
        run_ = fly_mission(
            mission,
            args.out,
            clock=mission_clock(mission),
            observer=getattr(args, "station_observer", None),  # the live page (--ui)
        )
    except FleetError as exc:
        print(error_line(f"flight: {exc}"), file=sys.stderr)
        return 1
    m = run_.result.metrics
    shown = {k: m.get(k) for k in SHOWN}
    shown["setpoint_hz_achieved"] = run_.station["setpoint_hz_achieved"]
    shown["lost"] = run_.station["lost"]
    if "wsn" in run_.station:
        shown["formation_rms_final_estimated"] = m.get("formation_rms_final_estimated")
        shown["estimate_hz_achieved"] = run_.station["wsn"]["estimate_hz_achieved"]
    print(json.dumps(jsonable(shown), indent=1, allow_nan=False))  # strict JSON: no NaN
    print(f"wrote {args.out}", file=sys.stderr)
    return 1 if run_.station["lost"] else 0
