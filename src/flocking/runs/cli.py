"""``flocking run``, ``flocking scenarios`` and ``flocking animate``: one run and its files.

Each command checks every argument and file first, then works; a refusal is a one-line
:class:`~flocking.base.errors.UsageError` (or another error of
:func:`flocking.base.errors.user_errors`).
The functions :func:`run_command`, :func:`list_scenarios` and :func:`animate_command` take plain
values, so other commands (``demo``) and tests call them without argparse.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import TextIO

from flocking.base.errors import UsageError

MAX_FPS = 120


class TimeProgress:
    """``label: t = 12.0 / 400.0 s`` on stderr while a run goes.

    On a terminal the line is redrawn in place at most every ``interval`` wall seconds. Off a
    terminal (a log, CI) a line is printed at the first frame, then each time another tenth of
    the simulated duration has passed (at most once per ``interval``) or every 10 wall seconds,
    and the last simulated time when the run ends.
    """

    def __init__(
        self,
        label: str,
        interval: float = 1.0,
        enabled: bool = True,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.interval = interval
        self.enabled = enabled
        self._stream = stream
        self._clock = clock
        self.start = clock()
        self.last: float | None = None
        self.last_tenth = -1
        self.t: float | None = None
        self.duration = 0.0
        self.shown_t: float | None = None

    @property
    def stream(self) -> TextIO:
        """Where the lines go: the given stream, else ``sys.stderr`` at the time of writing."""
        return self._stream if self._stream is not None else sys.stderr

    def _tty(self) -> bool:
        try:
            return bool(self.stream.isatty())
        except (AttributeError, ValueError, OSError):
            return False

    def _emit(self, now: float, end: str) -> None:
        self.last = now
        self.shown_t = self.t
        self.stream.write(
            f"{self.label}: t = {self.t:7.1f} / {self.duration:.1f} s  "
            f"({now - self.start:5.1f} s wall){end}"
        )
        self.stream.flush()

    def __call__(self, t: float, duration: float) -> None:
        """Report simulated time ``t`` of ``duration`` [s], if a line is due.

        Parameters
        ----------
        t : float, [s]
            Simulated time of the frame just recorded.
        duration : float, [s]
            Simulated duration of the run.
        """
        self.t, self.duration = t, duration
        if not self.enabled:
            return
        now = self._clock()
        tenth = int(10 * t / duration) if duration > 0 else 10
        if self._tty():
            if self.last is None or now - self.last >= self.interval:
                self._emit(now, "\r")
            return
        since = None if self.last is None else now - self.last
        if (
            since is None
            or since >= 10 * self.interval
            or (tenth > self.last_tenth and since >= self.interval)
        ):
            self.last_tenth = tenth
            self._emit(now, "\n")

    def done(self) -> None:
        """End the progress output: print the last time reached if not shown yet."""
        if not self.enabled:
            return
        tty = self._tty()
        if self.t is not None and self.shown_t != self.t:
            self._emit(self._clock(), "\n")
        elif tty and self.last is not None:
            self.stream.write("\n")
            self.stream.flush()


def _record_every_default() -> int:
    from flocking.scenarios.schema import SimulationSpec

    return next(f.default for f in fields(SimulationSpec) if f.name == "record_every")


def prepare_run(
    scenario: str,
    overrides: list[str] | None = None,
    algorithm: str | None = None,
    seed: int | None = None,
    record_every: int | None = None,
):
    """The validated scenario of ``flocking run`` (nothing is simulated or written)."""
    from flocking.scenarios.resolve import Override, resolve_scenario, set_overrides

    items = set_overrides(list(overrides or []))
    if record_every is not None:
        items.append(Override("simulation.record_every", record_every, "--record-every"))
    return resolve_scenario(scenario, items, algorithm=algorithm, seed=seed)


def run_figures(out: Path, result) -> list[str]:
    """``final.png`` and ``snapshots.png`` of a run; returns the names written."""
    from flocking.runs.plots import panels_figure, save_figure, snapshot_figure
    from flocking.scenarios.validate import scenario_param

    scen = result.scenario
    traj, obstacles = result.trajectory, result.world.obstacles
    d, dd = scenario_param(scen, "d"), scen.stop.delta_d
    title = f"{scen.name}, {scen.algorithm}, seed {scen.seed}"
    path = getattr(result.world.guide, "path", None)  # the planned path of global guidance
    save_figure(snapshot_figure(traj, obstacles, d, dd, -1, title, path), out / "final.png")
    save_figure(panels_figure(traj, obstacles, d, dd, 6, title, path), out / "snapshots.png")
    return ["final.png", "snapshots.png"]


def run_command(
    scenario: str,
    out: str | Path,
    *,
    overrides: list[str] | None = None,
    algorithm: str | None = None,
    seed: int | None = None,
    record_every: int | None = None,
    plot: bool = True,
    quiet: bool = False,
) -> int:
    """``flocking run``: validate, simulate, write the run folder, print a summary line."""
    from flocking.base.outdir import check_out_dir, writing_folder
    from flocking.runs.io import (
        COMPLETE,
        METRICS,
        SCENARIO,
        TRAJECTORY,
        run_metadata,
        save_run,
        write_marker,
    )
    from flocking.runs.runner import run_scenario

    scen = prepare_run(scenario, overrides, algorithm, seed, record_every)
    folder = check_out_dir(out)
    with writing_folder(folder):
        progress = TimeProgress(f"{scen.name}/{scen.algorithm}", enabled=not quiet)
        result = run_scenario(scen, progress, source=str(scenario))
        progress.done()
        meta = run_metadata()
        metrics = {**result.metrics, **meta}
        save_run(folder, scen, result.trajectory, metrics, complete=False)
        files = [TRAJECTORY, SCENARIO, METRICS]
        if plot:
            files += run_figures(folder, result)
        write_marker(folder, files, **meta)
    m = result.metrics
    print(
        f"{scen.name} / {scen.algorithm} / seed {scen.seed}: "
        f"stopped at t = {m['t_end']:.1f} s ({m['stop_reason']}), "
        f"settled: {m['settled']}, flocking path length: {m['flocking_path_length']:.1f} m, "
        f"min clearance: {m['min_clearance']:.2f} m, agent-steps inside: {m['agent_steps_inside']}"
    )
    print(f"wrote {folder}/{', '.join([*files, COMPLETE])}")
    return 0


def list_scenarios(name: str | None = None) -> int:
    """``flocking scenarios [NAME]``: list the built-ins, or print one fully resolved."""
    from flocking.scenarios import builtin_names, dumps, load_scenario

    if name is not None:
        print(dumps(load_scenario(name).to_dict()), end="")
        return 0
    for n in builtin_names():
        s = load_scenario(n)
        print(f"{n:16s} {s.agents.count:5d} agents  {len(s.spheres):3d} obstacles  {s.description}")
    return 0


def animate_command(run_dir: str, out: str | None = None, fps: int = 15) -> int:
    """``flocking animate``: a GIF (or MP4 with ffmpeg) of a run folder."""
    from flocking.base.outdir import check_out_file
    from flocking.runs.io import load_run
    from flocking.runs.plots import ANIMATION_SUFFIXES, animate, animation_path
    from flocking.scenarios import build_world
    from flocking.scenarios.validate import scenario_param

    if isinstance(fps, bool) or not isinstance(fps, int) or not 1 <= fps <= MAX_FPS:
        raise UsageError("--fps", f"must be an integer from 1 to {MAX_FPS}, got {fps!r}")
    if not str(run_dir).strip():
        raise UsageError("RUN_DIR", "empty; give a `flocking run` folder")
    if out is not None:
        check_out_file(out, "--out", ANIMATION_SUFFIXES)
    from flocking.runs.kinds import kind_of

    target = Path(out) if out is not None else Path(run_dir) / "animation.mp4"
    kind = kind_of(str(Path(run_dir) / "scenario.toml"))
    if kind is not None:
        obstacles, traj, spacing, tolerance = kind.load_run(Path(run_dir))
        check_out_file(animation_path(target), "--out", ANIMATION_SUFFIXES)
        written = animate(traj, obstacles, spacing, tolerance, target, fps=fps)
        print(f"wrote {written}")
        return 0
    scenario, traj, _ = load_run(Path(run_dir))
    check_out_file(animation_path(target), "--out", ANIMATION_SUFFIXES)
    written = animate(
        traj,
        build_world(scenario).obstacles,
        scenario_param(scenario, "d"),
        scenario.stop.delta_d,
        target,
        fps=fps,
    )
    print(f"wrote {written}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``run``, ``scenarios`` and ``animate``."""
    from flocking.algorithms import ALGORITHMS
    from flocking.scenarios import builtin_names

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
        help=f"record one frame every K steps (default {_record_every_default()})",
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(
        func=lambda a: run_command(
            a.scenario,
            a.out,
            overrides=a.set,
            algorithm=a.algorithm,
            seed=a.seed,
            record_every=a.record_every,
            plot=not a.no_plot,
            quiet=a.quiet,
        ),
        plots=True,
    )

    p = sub.add_parser("scenarios", help="list the built-in scenarios, or print one resolved")
    p.add_argument("name", nargs="?", help="print this scenario with every default filled in")
    p.set_defaults(func=lambda a: list_scenarios(a.name))

    p = sub.add_parser("animate", help="animate a run folder (GIF; MP4 when ffmpeg is there)")
    p.add_argument("run_dir")
    p.add_argument("--out", help="output file (.gif or .mp4); default RUN_DIR/animation.mp4")
    p.add_argument("--fps", type=int, default=15, help=f"frames per second, 1-{MAX_FPS}")
    p.set_defaults(
        func=lambda a: animate_command(a.run_dir, a.out, a.fps), plots=True, out_kind="file"
    )
