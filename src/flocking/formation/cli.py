"""``flocking formation``: fly a formation scenario with simulated quadrotors."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from flocking.formation.builtin_scenarios import builtin_formations, load_formation

SHOWN = (
    "formation_rms_final",
    "time_to_formation",
    "min_separation",
    "collision_steps",
    "inside_steps",
    "max_tilt_deg",
    "path_length_total",
    "localization_rmse",
)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add ``flocking formation`` and its options to ``subparsers``; returns its parser."""
    p = subparsers.add_parser(
        "formation",
        help="fly a quadrotor formation (the paper's Sec. 5.3) in simulation",
        description="Fly a formation scenario with simulated quadrotors (rigid bodies under a "
        "PX4-style cascade) guided by this project's flocking laws; write a run folder.",
    )
    p.add_argument(
        "scenario", nargs="?", help=f"a built-in name ({', '.join(builtin_formations())}) or a file"
    )
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a value, e.g. --set guidance.law=direct --set localization.enabled=true",
    )
    p.add_argument("--out", help="output folder")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument("--list", action="store_true", help="list the built-in formation scenarios")
    p.set_defaults(func=run_command)
    return p


def run_command(args: argparse.Namespace) -> int:
    """Run ``flocking formation``: fly the scenario, write the run folder, print its metrics.

    Returns
    -------
    int
        The exit code (0; bad input raises a user error, which the CLI turns into exit 2).
    """
    from flocking.scenarios.schema import ScenarioError

    if args.list or args.scenario is None:
        for name in builtin_formations():
            print(name)
        return 0
    if not args.out:
        raise ScenarioError("--out: an output folder is required")
    scenario = load_formation(args.scenario, args.set, args.seed)
    out = Path(args.out)
    from flocking.base.outdir import writing_folder
    from flocking.formation.io import save_formation_run
    from flocking.formation.run import run_formation

    # the folder is locked for the whole run (a second writer is refused at once) and the
    # temporary files of a killed run are removed; a run that fails leaves no new folder
    with writing_folder(out):
        result = run_formation(scenario)
        if not args.no_plot:
            import matplotlib

            matplotlib.use("Agg")
        save_formation_run(out, result, figures=not args.no_plot)
    shown = {k: result.metrics.get(k) for k in SHOWN if k in result.metrics}
    print(json.dumps(shown, indent=1), file=sys.stdout)
    print(f"wrote {out}", file=sys.stderr)
    return 0
