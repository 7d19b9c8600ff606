"""Fair comparison of algorithms: the same scenarios, the same seeds (hence the same starts)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flocking.experiments.executor import run_tasks
from flocking.experiments.run_task import make_task, run_one
from flocking.experiments.stats import compare_paired, summarize, summary_markdown

METRICS = ("flocking_path_length", "t_formed", "t_settled", "min_clearance")
SUCCESS = ("success", "safe", "reached", "connected")


@dataclass(frozen=True)
class Comparison:
    """Rows of every run, per-group summaries and paired ratios against the baseline."""

    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    ratios: list[dict[str, Any]]
    algorithms: tuple[str, ...]
    group_keys: tuple[str, ...]


def comparison_tasks(
    scenarios: list[str],
    algorithms: list[str],
    seeds: list[int],
    overrides: list[str] | None = None,
    grid_points: list[dict[str, Any]] | None = None,
    runs_dir: Path | None = None,
):
    """Every (scenario, grid point, algorithm, seed) as a task; seed 0's run folders are kept."""
    tasks = []
    for scen in scenarios:
        for point in grid_points or [{}]:
            extra = grid_overrides(point)
            for alg in algorithms:
                for k, seed in enumerate(seeds):
                    payload: dict[str, Any] = {
                        "scenario": scen,
                        "algorithm": alg,
                        "seed": seed,
                        "overrides": list(overrides or []) + extra,
                        "labels": dict(point),
                    }
                    if runs_dir is not None and k == 0 and not point:
                        payload["save_dir"] = str(runs_dir / f"{Path(scen).stem}-{alg}")
                    tasks.append(make_task(payload))
    return tasks


def grid_overrides(point: dict[str, Any]) -> list[str]:
    """``KEY=VALUE`` overrides of one grid point, the values written as TOML."""
    return [f"{k}={_toml(v)}" for k, v in point.items()]


def _toml(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def summarise(
    rows: list[dict[str, Any]], algorithms: list[str], group_keys: list[str]
) -> Comparison:
    """Summaries per (group, algorithm) and the paired path-length ratio vs the last algorithm."""
    by = ["scenario", *group_keys]
    summary = summarize(rows, [*by, "algorithm"], METRICS, success=SUCCESS)
    baseline = algorithms[-1]
    ratios = compare_paired(rows, by, "algorithm", baseline, ["flocking_path_length"])
    return Comparison(rows, summary, ratios, tuple(algorithms), tuple(group_keys))


def run_comparison(
    scenarios: list[str],
    algorithms: list[str],
    seeds: list[int],
    out: Path,
    overrides: list[str] | None = None,
    grid_points: list[dict[str, Any]] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | Callable = True,
) -> Comparison:
    """Run (or resume) a comparison whose runs are stored under ``out``."""
    tasks = comparison_tasks(scenarios, algorithms, seeds, overrides, grid_points, out / "runs")
    rows = run_tasks(tasks, run_one, out, workers=workers, scheduler=scheduler, progress=progress)
    keys = sorted({k for point in grid_points or [{}] for k in point})
    return summarise(rows, algorithms, keys)


def comparison_markdown(cmp: Comparison) -> str:
    """The summary tables as Markdown: per algorithm, then the paired ratios."""
    by = ["scenario", *cmp.group_keys]
    cols = [
        *by,
        "algorithm",
        "n",
        ("flocking_path_length", "flocking path length [m]"),
        ("t_formed", "t formed [s]"),
        ("t_settled", "t settled [s]"),
        ("success", "success rate"),
        ("min_clearance", "min clearance [m]"),
    ]
    base = cmp.algorithms[-1]
    ratio_cols = [
        *by,
        "algorithm",
        "n_pairs",
        ("flocking_path_length_ratio", f"path length / {base}"),
    ]
    return (
        summary_markdown(cmp.summary, cols, digits=4)
        + "\n\nPaired ratio of flocking path lengths (same seed, same start), geometric mean "
        "with 95% CI:\n\n"
        + summary_markdown([r for r in cmp.ratios if r.get("algorithm") != base], ratio_cols)
    )
