"""Fair comparison of algorithms: the same scenarios, the same seeds (hence the same starts)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from flocking.experiments.executor import Task, run_tasks
from flocking.experiments.run_task import make_task, run_one
from flocking.experiments.stats import compare_paired, summarize, summary_markdown
from flocking.experiments.store import RunStore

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
    tasks: tuple[Task, ...] = field(default=())

    @property
    def failed(self) -> list[dict[str, Any]]:
        """Rows of the runs that raised."""
        return [r for r in self.rows if r.get("status") != "ok"]


@dataclass(frozen=True)
class Plan:
    """The validated tasks of a comparison, built before anything runs."""

    tasks: list[Task]
    algorithms: list[str]
    group_keys: list[str]


def grid_overrides(point: dict[str, Any]) -> list[str]:
    """``KEY=VALUE`` overrides of one grid point, the values written as TOML."""
    return [f"{k}={_toml(v)}" for k, v in point.items()]


def _toml(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def _unique(values: list[Any], source: str, what: str) -> None:
    from flocking.base.errors import UsageError

    if not values:
        raise UsageError(source, f"no {what} given")
    seen: dict[Any, int] = {}
    for v in values:
        if v in seen:
            raise UsageError(source, f"{v!r} given twice")
        seen[v] = 1


def _stem(spec: str) -> str:
    return Path(spec).stem if spec.endswith(".toml") or "/" in spec else spec


def plan_comparison(
    scenarios: list[str],
    algorithms: list[str],
    seeds: list[int],
    overrides: list | None = None,
    grid_points: list[dict[str, Any]] | None = None,
    runs_dir: Path | None = None,
    *,
    sources: dict[str, str] | None = None,
) -> Plan:
    """Validate every input once and build every (scenario, grid point, algorithm, seed) task.

    Parameters
    ----------
    scenarios : list of str
        Built-in names or files (the ``scenario`` column shows them as given).
    algorithms : list of str
        The last one is the baseline of the ratios.
    seeds : list of int
    overrides : list of str or Override, optional
        ``KEY=VALUE`` strings (named ``--set ...`` in errors) or
        :class:`~flocking.scenarios.resolve.Override` objects.
    grid_points : list of dict, optional
        ``{key: value}`` per grid point; the keys become columns.
    runs_dir : Path, optional
        Seed 0's run folders (``runs_dir/STEM-ALGORITHM``) of the points without a grid go here.
    sources : dict, optional
        What errors name for ``scenarios``, ``algorithms``, ``seeds`` and ``grid``
        (defaults: the command line's ``scenarios``, ``--algorithms``, ``--seeds``, ``grid``).

    Raises
    ------
    ScenarioError, UsageError
        One line naming the input that is wrong; nothing has run.
    """
    from flocking.algorithms import ALGORITHMS
    from flocking.base.errors import UsageError
    from flocking.scenarios import scenario_source
    from flocking.scenarios.resolve import Override, resolve_raw, set_overrides

    src = {"scenarios": "scenarios", "algorithms": "--algorithms", "seeds": "--seeds"}
    src["grid"] = "grid"
    src.update(sources or {})
    _unique(list(scenarios), src["scenarios"], "scenario")
    _unique(list(algorithms), src["algorithms"], "algorithm")
    for a in algorithms:
        if a not in ALGORITHMS:
            raise UsageError(
                src["algorithms"], f"unknown {a!r}; choose from {', '.join(ALGORITHMS)}"
            )
    _unique(list(seeds), src["seeds"], "seed")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise UsageError(src["seeds"], f"seeds must be integers >= 0, got {s!r}")
    common = [o if isinstance(o, Override) else None for o in overrides or []]
    if any(o is None for o in common):
        common = set_overrides([str(o) for o in overrides or []])
    points = grid_points or [{}]
    stems: dict[str, str] = {}
    firsts: dict[str, str] = {}
    tasks: list[Task] = []
    for spec in scenarios:
        raw, source = scenario_source(spec)
        stem = _stem(spec)
        if stem in stems:
            raise UsageError(
                src["scenarios"],
                f"{stems[stem]} and {spec} share the name {stem!r} (their run folders would "
                "collide); rename one",
            )
        stems[stem] = spec
        for point in points:
            extra = [Override(k, v, f"{src['grid']}.{k} = {_toml(v)}") for k, v in point.items()]
            for alg in algorithms:
                items = [*common, *extra, Override("algorithm", alg, src["algorithms"])]
                items.append(Override("seed", seeds[0], src["seeds"]))
                resolved = resolve_raw(raw, source, items).to_dict()
                if not point and alg == algorithms[0]:
                    key = repr({k: v for k, v in resolved.items() if k != "description"})
                    if key in firsts:
                        raise UsageError(
                            src["scenarios"],
                            f"{spec} is the same scenario as {firsts[key]} once "
                            "--algorithms, --seeds and the overrides apply; give it once",
                        )
                    firsts[key] = spec
                for k, seed in enumerate(seeds):
                    save = None
                    if runs_dir is not None and k == 0 and not point:
                        # absolute: a worker may run in another working directory
                        save = str(Path(runs_dir).absolute() / f"{stem}-{alg}")
                    tasks.append(
                        make_task(
                            {**resolved, "seed": seed},
                            source=source,
                            label=spec,
                            labels=dict(point),
                            save_dir=save,
                        )
                    )
    ids = [t.id for t in tasks]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise UsageError(src["grid"], f"two grid points give the same run ({dup}); drop one")
    keys = sorted({k for point in points for k in point})
    return Plan(tasks, list(algorithms), keys)


def _is_number(v: Any) -> bool:
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool))


def row_problem(row: dict[str, Any]) -> str | None:
    """Why a stored row cannot be reused (None when it can).

    A ``failed`` row is usable (its error is reported); an ``ok`` row needs every metric as a
    number or null and every success flag as true/false.
    """
    status = row.get("status")
    if status == "failed":
        return None if isinstance(row.get("error"), str | type(None)) else "error is not text"
    if status != "ok":
        return f"status {status!r}"
    for key in METRICS:
        if key not in row:
            return f"no {key}"
        if not _is_number(row[key]):
            return f"{key} is {type(row[key]).__name__} {row[key]!r}, not a number"
    for key in SUCCESS:
        if not isinstance(row.get(key), bool):
            return f"{key} is {row.get(key)!r}, not true/false"
    return None


def stale_rows(store: RunStore, tasks: list[Task]) -> dict[str, str]:
    """Ids of ``tasks`` whose stored row is unusable, or whose run folder is not this task's."""
    from flocking.runs.io import read_marker

    stored = store.rows_by_id()
    bad: dict[str, str] = {}
    for task in tasks:
        row = stored.get(task.id)
        if row is None:
            continue
        problem = row_problem(row)
        if problem is not None:
            bad[task.id] = problem
        elif row.get("status") == "ok" and task.payload.get("save_dir"):
            marker = read_marker(Path(task.payload["save_dir"]))
            if marker is None or marker.get("id") != task.id:
                bad[task.id] = "its run folder is missing or holds another run"
    return bad


def summarise(
    rows: list[dict[str, Any]], algorithms: list[str], group_keys: list[str]
) -> Comparison:
    """Summaries per (group, algorithm) and the paired path-length ratio vs the last algorithm."""
    by = ["scenario", *group_keys]
    summary = summarize(rows, [*by, "algorithm"], METRICS, success=SUCCESS)
    baseline = algorithms[-1]
    ratios = compare_paired(rows, by, "algorithm", baseline, ["flocking_path_length"])
    return Comparison(rows, summary, ratios, tuple(algorithms), tuple(group_keys))


def _relabel(rows: list[dict[str, Any]], tasks: list[Task]) -> list[dict[str, Any]]:
    """Rows with this invocation's labels (a resumed row may have been stored from elsewhere)."""
    out = []
    for row, task in zip(rows, tasks, strict=True):
        row = dict(row)
        # the id hashes the algorithm, the seed and the labels: the task's values are the truth
        row["scenario"] = task.payload["label"]
        row["algorithm"] = task.payload["scenario"]["algorithm"]
        row["seed"] = task.payload["scenario"]["seed"]
        row.update(task.payload["labels"])
        out.append(row)
    return out


def run_plan(
    plan: Plan,
    out: Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | Callable = True,
    warn: Callable[[str], None] | None = None,
) -> Comparison:
    """Run (or resume) the tasks of ``plan`` with their rows stored in ``out/runs.jsonl``.

    Stored rows that cannot be reused (:func:`row_problem`) are run again; ``warn`` gets one
    line about them.
    """
    store = RunStore(out)
    bad = stale_rows(store, plan.tasks)
    if bad and warn is not None:
        first_id, why = next(iter(bad.items()))
        warn(
            f"{store.path}: {len(bad)} stored row(s) cannot be reused and run again "
            f"(first: {first_id}: {why})"
        )
    from flocking.runs.io import run_metadata

    meta = run_metadata()  # a failed row gets this process's; a finished one its worker's

    def defaults(task: Task) -> dict[str, Any]:
        scen = task.payload["scenario"]
        out = {"scenario": task.payload["label"], "algorithm": scen["algorithm"]}
        return {**out, "seed": scen["seed"], **task.payload["labels"], **meta}

    rows = run_tasks(
        plan.tasks,
        run_one,
        store,
        workers=workers,
        scheduler=scheduler,
        progress=progress,
        rerun=bad,
        row_defaults=defaults,
    )
    rows = _relabel(rows, plan.tasks)
    cmp = summarise(rows, plan.algorithms, plan.group_keys)
    return Comparison(cmp.rows, cmp.summary, cmp.ratios, cmp.algorithms, cmp.group_keys,
                      tuple(plan.tasks))  # fmt: skip


def run_comparison(
    scenarios: list[str],
    algorithms: list[str],
    seeds: list[int],
    out: Path,
    overrides: list | None = None,
    grid_points: list[dict[str, Any]] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | Callable = True,
) -> Comparison:
    """Validate, then run (or resume) a comparison whose runs are stored under ``out``."""
    out = Path(out)
    plan = plan_comparison(scenarios, algorithms, seeds, overrides, grid_points, out / "runs")
    return run_plan(plan, out, workers, scheduler, progress)


def tables_markdown(
    cmp: Comparison,
    metrics: list[tuple[str, str]],
    ratio_metrics: list[tuple[str, str]],
    ratio_caption: str,
) -> str:
    """The summary tables of any comparison (flocking runs, formation flights) as Markdown.

    Parameters
    ----------
    cmp : Comparison
    metrics : list of (key, header)
        Columns of the summary table after the scenario, the grid keys, the algorithm and
        ``n``: mean with its 95% CI.
    ratio_metrics : list of (key, header)
        Columns of the paired-ratio table after ``n_pairs``; ``{base}`` in a header is the
        algorithm the others are divided by (the last one).
    ratio_caption : str
        The line above the ratio table (without its colon).
    """
    by = ["scenario", *cmp.group_keys]
    base = cmp.algorithms[-1]
    cols = [*by, "algorithm", "n", *metrics]
    ratio_cols = [
        *by,
        "algorithm",
        "n_pairs",
        *[(k, h.format(base=base)) for k, h in ratio_metrics],
    ]
    return (
        summary_markdown(cmp.summary, cols, digits=4)
        + f"\n\n{ratio_caption}:\n\n"
        + summary_markdown([r for r in cmp.ratios if r.get("algorithm") != base], ratio_cols)
    )


def comparison_markdown(cmp: Comparison) -> str:
    """The summary tables as Markdown: per algorithm, then the paired ratios."""
    return tables_markdown(
        cmp,
        [
            ("flocking_path_length", "flocking path length [m]"),
            ("t_formed", "t formed [s]"),
            ("t_settled", "t settled [s]"),
            ("success", "success rate"),
            ("min_clearance", "min clearance [m]"),
        ],
        [("flocking_path_length_ratio", "path length / {base}")],
        "Paired ratio of flocking path lengths (same seed, same start), geometric mean with 95% CI",
    )
