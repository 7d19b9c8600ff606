"""``flocking compare``, ``flocking sweep`` and ``flocking demo``.

Every input (scenarios, overrides, algorithms, seeds, the sweep file, ``--out``, ``--workers``,
``--scheduler``) is checked before the first run starts; then the output folder is locked (a
second process on the same ``--out`` is refused), the runs go to ``runs.jsonl`` as each ends,
and the tables, figures and ``complete.json`` are written last.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flocking.base.errors import UsageError, warn

MAX_SEEDS = 10_000
MAX_TASKS = 200_000


def check_workers(workers: int | None) -> None:
    """Refuse a ``--workers`` count below 1 (None: the default, accepted).

    Raises
    ------
    UsageError
        Naming ``--workers`` and the allowed range.
    """
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise UsageError("--workers", f"must be >= 1, got {workers}")


def check_scheduler(scheduler: str | None) -> None:
    """Refuse a malformed or unreachable ``--scheduler`` in seconds, and a missing dask."""
    if scheduler is None:
        return
    from flocking.experiments.executor import check_scheduler_address

    check_scheduler_address(scheduler)
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError(
            "--scheduler", "needs dask.distributed: pip install 'flocking[distributed]'"
        ) from None


def parse_algorithms(text: str) -> list[str]:
    """``fmoa,olfati-saber`` as a list; empty entries are refused."""
    algs = [a.strip() for a in str(text).split(",")]
    if not any(algs):
        raise UsageError("--algorithms", "empty; give e.g. fmoa,olfati-saber")
    if not all(algs):
        raise UsageError("--algorithms", f"an empty name in {text!r}")
    return algs


def seeds_from_count(n: int, flag: str = "--seeds") -> list[int]:
    """The seeds ``0 .. n - 1`` of a seed count given with ``flag``.

    Parameters
    ----------
    n : int
        Number of seeds, 1 to :data:`MAX_SEEDS`.
    flag : str
        The option named in the error.

    Returns
    -------
    list of int

    Raises
    ------
    UsageError
        When ``n`` is not an integer in range.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UsageError(flag, f"must be >= 1, got {n}")
    if n > MAX_SEEDS:
        raise UsageError(flag, f"at most {MAX_SEEDS}, got {n}")
    return list(range(n))


def _check_size(n_tasks: int, source: str) -> None:
    if n_tasks > MAX_TASKS:
        raise UsageError(source, f"{n_tasks} runs; at most {MAX_TASKS} in one comparison")


def _check_store(out: Path) -> None:
    runs = out / "runs.jsonl"
    if runs.exists() and not runs.is_file():
        raise UsageError(f"--out {out}", "its runs.jsonl is not a file")


def _report(cmp, out: Path, title: str) -> int:
    from flocking.experiments.report import write_report

    md, written = write_report(cmp, out, title)
    print(md)
    failed = cmp.failed
    print(f"\nwrote {out}/{', '.join([*written, 'complete.json'])}")
    if failed and len(failed) == len(cmp.rows):
        first = (failed[0].get("error") or "").splitlines()
        print(
            f"flocking: error: all {len(failed)} runs raised (first: "
            f"{first[0] if first else '?'}); see {out}/runs.jsonl",
            file=sys.stderr,
        )
        return 1
    if failed:
        warn(f"{len(failed)} of {len(cmp.rows)} runs raised; see {out}/runs.jsonl")
    return 0


def execute(plan, out: Path, workers, scheduler, quiet: bool, title: str) -> int:
    """Run a validated plan into ``out`` (locked) and write its report."""
    from flocking.base.outdir import writing_folder
    from flocking.experiments.compare import run_plan

    with writing_folder(out, sub=("runs",)):
        cmp = run_plan(plan, out, workers, scheduler, not quiet, warn=warn)
        return _report(cmp, out, title)


def compare_command(
    scenarios: list[str] | None = None,
    algorithms: str | list[str] = "fmoa,olfati-saber",
    seeds: int = 5,
    out: str | Path = "out/compare",
    overrides: list[str] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
) -> int:
    """``flocking compare``: every algorithm on the same scenarios and seeds."""
    from flocking.base.outdir import check_out_dir
    from flocking.experiments.compare import plan_comparison
    from flocking.experiments.suite import SUITE

    algs = parse_algorithms(algorithms) if isinstance(algorithms, str) else list(algorithms)
    seed_list = seeds_from_count(seeds)
    check_workers(workers)
    specs = list(SUITE) if not scenarios else list(scenarios)
    _check_size(len(specs) * len(algs) * len(seed_list), "--seeds")
    folder = check_out_dir(out)
    _check_store(folder)
    from flocking.runs.kinds import kind_of, kinds_of

    kinds = kinds_of(specs)
    if len(kinds) > 1:
        named = " and ".join([*sorted(k for k in kinds if k), *(["flocking"] * (None in kinds))])
        raise UsageError("scenarios", f"mixes {named} scenarios; compare each apart")
    if kinds != {None}:
        return kind_of(specs[0]).compare(
            specs, algs, seed_list, folder, overrides, workers, scheduler, quiet
        )
    plan = plan_comparison(specs, algs, seed_list, overrides, None, folder / "runs")
    check_scheduler(scheduler)
    return execute(plan, folder, workers, scheduler, quiet, "flocking compare")


def sweep_command(
    spec: str,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    quiet: bool = False,
) -> int:
    """``flocking sweep``: a grid of scenarios x parameters x algorithms x seeds."""
    from flocking.base.outdir import check_out_dir
    from flocking.experiments.compare import plan_comparison
    from flocking.experiments.sweep_spec import load_sweep_spec
    from flocking.scenarios.resolve import set_overrides

    sw = load_sweep_spec(Path(spec))
    check_workers(workers)
    n = len(sw.scenarios) * len(sw.grid_points) * len(sw.algorithms) * len(sw.seeds)
    _check_size(n, f"{spec}: grid")
    folder = check_out_dir(out if out is not None else Path("out") / Path(spec).stem)
    _check_store(folder)
    from flocking.runs.kinds import kind_of

    kind = kind_of(sw.scenarios[0])
    if kind is not None:
        return kind.compare(
            sw.scenarios, sw.algorithms, sw.seeds, folder, sw.overrides, workers, scheduler,
            quiet, sw.grid_points,
        )  # fmt: skip
    items = set_overrides(sw.overrides, lambda i, s: f"{spec}: set[{i}] = {s!r}")
    plan = plan_comparison(
        sw.scenarios,
        sw.algorithms,
        sw.seeds,
        items,
        sw.grid_points,
        folder / "runs",
        sources={
            "scenarios": f"{spec}: scenarios",
            "algorithms": f"{spec}: algorithms",
            "seeds": f"{spec}: seeds",
            "grid": f"{spec}: grid",
        },
    )
    check_scheduler(scheduler)
    return execute(plan, folder, workers, scheduler, quiet, f"flocking sweep {spec}")


def _add_exec(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, help="processes (default: every core)")
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="send runs to a Dask distributed scheduler instead",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``compare`` and ``sweep``."""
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
    _add_exec(p)
    p.set_defaults(
        func=lambda a: compare_command(
            a.scenarios, a.algorithms, a.seeds, a.out, a.set, a.workers, a.scheduler, a.quiet
        ),
        plots=True,
    )

    p = sub.add_parser("sweep", help="run a grid of scenarios x parameters x seeds")
    p.add_argument("spec", help="sweep file (TOML)")
    p.add_argument("--out", help="output folder (default out/SPEC-NAME; resumable)")
    _add_exec(p)
    p.set_defaults(
        func=lambda a: sweep_command(a.spec, a.out, a.workers, a.scheduler, a.quiet), plots=True
    )
