"""Command line: thin subcommands over importable functions.

Every bad input ends in one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from dataclasses import fields
from pathlib import Path

from flocking.algorithms import ALGORITHMS, ParameterError
from flocking.experiments.executor import ExecutorError
from flocking.fast import BackendError
from flocking.scenarios import ScenarioError, builtin_names, dumps, load_scenario
from flocking.scenarios.schema import SimulationSpec
from flocking.simulation import SimulationError

EXIT_USAGE = 2


class TimeProgress:
    """``t = 12.0 / 400.0 s`` on stderr, at most every ``interval`` wall seconds."""

    def __init__(self, label: str, interval: float = 1.0, enabled: bool = True) -> None:
        self.label = label
        self.interval = interval
        self.enabled = enabled
        self.last = 0.0
        self.start = time.monotonic()
        self.tty = sys.stderr.isatty()

    def __call__(self, t: float, duration: float) -> None:
        now = time.monotonic()
        if not self.enabled or now - self.last < (
            self.interval if self.tty else 10 * self.interval
        ):
            return
        self.last = now
        end = "\r" if self.tty else "\n"
        print(
            f"{self.label}: t = {t:7.1f} / {duration:.1f} s  ({now - self.start:5.1f} s wall)",
            end=end,
            file=sys.stderr,
            flush=True,
        )

    def done(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def _save_run_figures(out: Path, result) -> None:
    from flocking.plots import panels_figure, save_figure, snapshot_figure

    prm = result.scenario.params
    obstacles = result.world.obstacles
    dd = result.scenario.stop.delta_d
    title = f"{result.scenario.name}, {result.scenario.algorithm}, seed {result.scenario.seed}"
    save_figure(
        snapshot_figure(result.trajectory, obstacles, prm["d"], dd, -1, title), out / "final.png"
    )
    save_figure(
        panels_figure(result.trajectory, obstacles, prm["d"], dd, 6, title), out / "snapshots.png"
    )


def cmd_run(args: argparse.Namespace) -> int:
    from flocking.io import save_run
    from flocking.runner import run_scenario

    overrides = list(args.set or [])
    if args.record_every is not None:
        overrides.append(f"simulation.record_every={args.record_every}")
    scenario = load_scenario(args.scenario, overrides, args.algorithm, args.seed)
    progress = TimeProgress(f"{scenario.name}/{scenario.algorithm}", enabled=not args.quiet)
    result = run_scenario(scenario, progress, source=args.scenario)
    progress.done()
    out = Path(args.out)
    save_run(out, scenario, result.trajectory, result.metrics)
    if not args.no_plot:
        _save_run_figures(out, result)
    m = result.metrics
    print(
        f"{scenario.name} / {scenario.algorithm} / seed {scenario.seed}: "
        f"stopped at t = {m['t_end']:.1f} s ({m['stop_reason']}), "
        f"settled: {m['settled']}, flocking path length: {m['flocking_path_length']:.1f} m, "
        f"min clearance: {m['min_clearance']:.2f} m, agent-steps inside: {m['agent_steps_inside']}"
    )
    print(
        f"wrote {out}/trajectory.npz, scenario.toml, metrics.json"
        + ("" if args.no_plot else ", final.png, snapshots.png")
    )
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    if args.name:
        print(dumps(load_scenario(args.name).to_dict()), end="")
        return 0
    for name in builtin_names():
        s = load_scenario(name)
        print(
            f"{name:16s} {s.agents.count:5d} agents  {len(s.spheres):3d} obstacles  {s.description}"
        )
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from flocking.io import load_run
    from flocking.plots import animate
    from flocking.scenarios import build_world

    try:
        scenario, traj, _ = load_run(Path(args.run_dir))
    except FileNotFoundError as exc:
        raise ScenarioError(str(exc)) from None
    out = Path(args.out) if args.out else Path(args.run_dir) / "animation.mp4"
    written = animate(
        traj,
        build_world(scenario).obstacles,
        scenario.params["d"],
        scenario.stop.delta_d,
        out,
        fps=args.fps,
    )
    print(f"wrote {written}")
    return 0


def _write_rows_csv(rows: list[dict], path: Path) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r if k not in ("overrides",)))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k) for k in keys})


def _report_comparison(cmp, out: Path, title: str) -> None:
    from flocking.experiments.compare import comparison_markdown
    from flocking.plots import path_length_figure, save_figure

    _write_rows_csv(cmp.rows, out / "runs.csv")
    md = comparison_markdown(cmp)
    stamp = time.strftime("%Y-%m-%d")
    (out / "summary.md").write_text(f"# {title}\n\nMeasured {stamp}.\n\n{md}\n")
    print(md)
    if not cmp.group_keys:
        save_figure(
            path_length_figure(cmp.summary, cmp.algorithms, cmp.ratios), out / "figure7.png"
        )
    runs = out / "runs"
    if runs.exists():
        from flocking.io import load_run
        from flocking.plots import panels_figure
        from flocking.scenarios import build_world

        for folder in sorted(runs.iterdir()):
            if folder.name.endswith("-fmoa") and (folder / "trajectory.npz").exists():
                scen, traj, _ = load_run(folder)
                fig = panels_figure(
                    traj,
                    build_world(scen).obstacles,
                    scen.params["d"],
                    scen.stop.delta_d,
                    6,
                    f"{scen.name}, FMOA, seed {scen.seed}",
                )
                save_figure(fig, out / f"figure6-{folder.name[: -len('-fmoa')]}.png")
    failed = [r for r in cmp.rows if r.get("status") == "failed"]
    if failed:
        print(f"\n{len(failed)} run(s) raised; see {out}/runs.jsonl", file=sys.stderr)
    print(f"\nwrote {out}/runs.jsonl, runs.csv, summary.md, figure7.png, figure6-*.png")


def _algorithms(text: str) -> list[str]:
    algs = [a.strip() for a in text.split(",") if a.strip()]
    for a in algs:
        if a not in ALGORITHMS:
            raise ScenarioError(f"--algorithms: unknown {a!r}; choose from {', '.join(ALGORITHMS)}")
    return algs


def cmd_compare(args: argparse.Namespace) -> int:
    from flocking.experiments.compare import run_comparison
    from flocking.experiments.suite import SUITE

    scenarios = args.scenarios or list(SUITE)
    for s in scenarios:
        load_scenario(s, args.set)  # refuse bad input before any run starts
    if args.seeds < 1:
        raise ScenarioError(f"--seeds: must be >= 1, got {args.seeds}")
    out = Path(args.out)
    cmp = run_comparison(
        scenarios,
        _algorithms(args.algorithms),
        list(range(args.seeds)),
        out,
        args.set,
        None,
        args.workers,
        args.scheduler,
        not args.quiet,
    )
    _report_comparison(cmp, out, "flocking compare")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from flocking.experiments.compare import grid_overrides, run_comparison
    from flocking.experiments.sweep_spec import load_sweep_spec
    from flocking.scenarios import apply_overrides, scenario_from_dict, scenario_source

    spec = load_sweep_spec(Path(args.spec))
    for s in spec.scenarios:
        raw, src = scenario_source(s)
        for point in spec.grid_points:
            items = spec.overrides + grid_overrides(point)
            scenario_from_dict(apply_overrides(raw, items, src), src)
    out = Path(args.out) if args.out else Path("out") / Path(args.spec).stem
    cmp = run_comparison(
        spec.scenarios,
        spec.algorithms,
        spec.seeds,
        out,
        spec.overrides,
        spec.grid_points,
        args.workers,
        args.scheduler,
        not args.quiet,
    )
    _report_comparison(cmp, out, f"flocking sweep {args.spec}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from flocking.experiments.suite import DEMO

    out = Path(args.out)
    run_args = argparse.Namespace(
        scenario="paper",
        algorithm="fmoa",
        seed=None,
        set=[],
        record_every=None,
        out=str(out / "paper-fmoa"),
        no_plot=False,
        quiet=args.quiet,
    )
    cmd_run(run_args)
    cmp_args = argparse.Namespace(
        scenarios=list(DEMO),
        algorithms="fmoa,olfati-saber",
        seeds=args.seeds,
        set=[],
        out=str(out / "compare"),
        workers=None,
        scheduler=None,
        quiet=args.quiet,
    )
    return cmd_compare(cmp_args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flocking",
        description="Multi-agent flocking with obstacle avoidance: Olfati-Saber and FMOA.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="simulate one scenario and write its run folder")
    p.add_argument("scenario", help=f"a built-in name ({', '.join(builtin_names())}) or a file")
    p.add_argument("--algorithm", choices=list(ALGORITHMS), help="override the scenario's law")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scenario value, e.g. --set c1_alpha=4 --set agents.count=50",
    )
    p.add_argument(
        "--record-every",
        type=int,
        help=f"record one frame every K steps (default "
        f"{next(f.default for f in fields(SimulationSpec) if f.name == 'record_every')})",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("scenarios", help="list the built-in scenarios, or print one resolved")
    p.add_argument("name", nargs="?", help="print this scenario with every default filled in")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("animate", help="animate a run folder (GIF; MP4 when ffmpeg is there)")
    p.add_argument("run_dir")
    p.add_argument("--out", help="output file (.gif or .mp4); default RUN_DIR/animation.mp4")
    p.add_argument("--fps", type=int, default=15)
    p.set_defaults(func=cmd_animate)

    def add_exec(p: argparse.ArgumentParser) -> None:
        p.add_argument("--workers", type=int, help="processes (default: every core)")
        p.add_argument(
            "--scheduler",
            metavar="tcp://HOST:PORT",
            help="send runs to a Dask distributed scheduler instead",
        )
        p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = sub.add_parser("compare", help="run algorithms on the same scenarios and seeds")
    p.add_argument("scenarios", nargs="*", help="built-in names or files (default: the suite)")
    p.add_argument(
        "--algorithms",
        default="fmoa,olfati-saber",
        help="comma-separated; the last is the baseline of the ratios",
    )
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override for every run")
    p.add_argument("--out", default="out/compare", help="output folder (resumable)")
    add_exec(p)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("sweep", help="run a grid of scenarios x parameters x seeds")
    p.add_argument("spec", help="sweep file (TOML)")
    p.add_argument("--out", help="output folder (default out/SPEC-NAME; resumable)")
    add_exec(p)
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("demo", help="what `make demo` runs: the paper scenario and a comparison")
    p.add_argument("--out", default="out")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_demo)

    try:
        from flocking.localization import cli as localization_cli
    except ImportError:
        localization_cli = None
    if localization_cli is not None and hasattr(localization_cli, "add_parser"):
        localization_cli.add_parser(sub)
    from flocking.formation import cli as formation_cli

    formation_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, ParameterError, SimulationError, ExecutorError, BackendError) as exc:
        print(f"flocking: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("flocking: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
