"""Formation flights compared as flocking runs are: the same resumable task engine (process pool
or Dask), the same starts for every guidance law (the seed), paired statistics.

``flocking compare formation-same-height formation-obstacle --algorithms fmoa,direct,capt``
comes here when every scenario named is a formation scenario; ``--algorithms`` are then guidance
laws. A task carries the fully resolved formation scenario, and its id hashes it with the package
version, so an edited file reruns and an unchanged run is kept.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from flocking.experiments.compare import Comparison, Plan
from flocking.experiments.executor import Task

METRICS = (
    "formation_rms_final",
    "time_to_formation",
    "min_separation",
    "path_length_total",
    "max_tilt_deg",
    "collision_steps",
    "inside_steps",
    "centre_inside_steps",
    "min_clearance",
    "localization_rmse",
    "assignment_loss",
)
SUCCESS = ("success", "formed", "safe")
KIND = "formation"


def is_formation_spec(spec: str) -> bool:
    """Whether ``spec`` names a built-in formation scenario or a TOML file with ``[formation]``
    or ``[vehicles]`` (a flocking scenario has neither)."""
    from flocking.formation.builtin_scenarios import builtin_formations
    from flocking.scenarios.schema import ScenarioError
    from flocking.scenarios.toml_io import read_toml

    if spec in builtin_formations():
        return True
    path = Path(spec)
    if not path.is_file():
        return False
    try:
        raw = read_toml(path)
    except ScenarioError:
        return False
    return "formation" in raw or "vehicles" in raw


def run_formation_task(payload: dict[str, Any]) -> dict[str, Any]:
    """See :func:`formation_row`."""
    return formation_row(payload)


def formation_row(payload: dict[str, Any]) -> dict[str, Any]:
    """One formation flight -> one flat row: its metrics, ``formed`` (the RMS fell below the
    tolerance and stayed), ``safe`` (no collision, no vehicle's body inside an obstacle:
    ``inside_steps`` counts the body, a ball of the preset's ``body_radius``) and ``success``
    (both)."""
    from flocking.base.version import __version__
    from flocking.formation.run import run_formation
    from flocking.formation.scenario import formation_from_dict

    scenario = formation_from_dict(payload["scenario"], payload.get("source", "scenario"))
    m = dict(run_formation(scenario).metrics)
    m.pop("path_length", None)  # per vehicle: the total is the column
    m["scenario"] = payload["label"]
    m.update(payload.get("labels", {}))
    m["algorithm"] = scenario.guidance.law
    m["formed"] = m["time_to_formation"] is not None
    m["safe"] = m["collision_steps"] == 0 and m["inside_steps"] == 0
    m["success"] = m["formed"] and m["safe"]
    m["version"] = __version__
    return m


def formation_task(
    resolved: dict[str, Any], source: str, label: str, labels: dict[str, Any] | None = None
) -> Task:
    """The comparison task of one resolved formation scenario.

    Parameters
    ----------
    resolved : dict
        The scenario as :meth:`FormationScenario.to_dict` gives it (law and seed included).
    source : str
        Where the scenario came from (a built-in name or a file).
    label : str
        Its name in the tables.
    labels : dict, optional
        Extra columns (a grid point's keys and values).

    Returns
    -------
    Task
        Its id ``<name>-<law>-s<seed>-<digest>``: the digest (sha256 of the scenario, labels and
        version) makes a re-run of the same inputs find its stored row.
    """
    from flocking.base.version import __version__

    labels = dict(labels or {})
    key = {"kind": KIND, "scenario": resolved, "labels": labels, "version": __version__}
    blob = json.dumps(key, sort_keys=True, allow_nan=False, separators=(",", ":"))
    digest = hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(resolved.get("name", "formation")))[:40]
    law, seed = resolved["guidance"]["law"], resolved["seed"]
    tid = f"{name}-{law}-s{seed}-{digest}"
    payload = {"kind": KIND, "scenario": resolved, "source": source, "label": label,
               "labels": labels, "id": tid}  # fmt: skip
    return Task(tid, payload)


def plan_formation_comparison(
    scenarios: list[str],
    laws: list[str],
    seeds: list[int],
    overrides: list[str] | None = None,
    grid_points: list[dict[str, Any]] | None = None,
) -> Plan:
    """Validate every formation scenario once and build every (scenario, grid point, law, seed)
    task; a grid point's keys become columns."""
    from flocking.base.errors import UsageError
    from flocking.formation.builtin_scenarios import load_formation
    from flocking.formation.guidance import LAWS

    for law in laws:
        if law not in LAWS:
            raise UsageError("--algorithms", f"unknown guidance law {law!r}; choose from "
                             f"{', '.join(LAWS)}")  # fmt: skip
    from flocking.experiments.compare import grid_overrides

    points = grid_points or [{}]
    tasks = []
    for spec in scenarios:
        for point in points:
            for law in laws:
                for seed in seeds:
                    items = [*(overrides or []), *grid_overrides(point), f"guidance.law={law}"]
                    scenario = load_formation(spec, items, seed)
                    tasks.append(formation_task(scenario.to_dict(), spec, spec, point))
    keys = sorted({k for point in points for k in point})
    return Plan(tasks, list(laws), keys)


def summarise_formations(
    rows: list[dict[str, Any]], laws: list[str], group_keys: list[str] = ()
) -> Comparison:
    """Per-group summary (mean and 95% CI) and paired ratios of formation rows.

    Parameters
    ----------
    rows : list of dict
        One row per run (``runs.jsonl``).
    laws : list of str
        The guidance laws compared; the last one is the base of the ratios.
    group_keys : list of str
        Grid columns to group by, besides the scenario.

    Returns
    -------
    Comparison
    """
    from flocking.experiments.stats import compare_paired, summarize

    by = ["scenario", *group_keys]
    summary = summarize(rows, [*by, "algorithm"], METRICS, success=SUCCESS)
    ratios = compare_paired(
        rows, by, "algorithm", laws[-1], ["path_length_total", "time_to_formation"]
    )
    return Comparison(rows, summary, ratios, tuple(laws), tuple(group_keys))


def formation_markdown(cmp: Comparison) -> str:
    """The summary table (mean and 95% CI per scenario and law) and the paired ratios, by
    the compares' one table writer (:func:`flocking.experiments.compare.tables_markdown`)."""
    from flocking.experiments.compare import tables_markdown

    return tables_markdown(
        cmp,
        [
            ("formation_rms_final", "final RMS [m]"),
            ("time_to_formation", "time to formation [s]"),
            ("min_separation", "min separation [m]"),
            ("path_length_total", "total path [m]"),
            ("max_tilt_deg", "max tilt [deg]"),
            ("min_clearance", "min body clearance [m]"),
            ("inside_steps", "body-inside frames"),
            ("success", "success rate"),
        ],
        [
            ("path_length_total_ratio", "path / {base}"),
            ("time_to_formation_ratio", "time to formation / {base}"),
        ],
        "Paired ratios (same seed, same start), geometric mean with 95% CI",
    )


def execute_formations(
    plan: Plan, out: Path, workers, scheduler, quiet: bool, warn
) -> tuple[Comparison, str, list[str]]:
    """Run (or resume) ``plan`` into ``out``: ``runs.jsonl``, ``runs.csv``, ``summary.md``."""
    from flocking.base.atomic import write_text
    from flocking.experiments.executor import run_tasks
    from flocking.experiments.report import write_rows_csv
    from flocking.experiments.store import RunStore

    def defaults(task: Task) -> dict[str, Any]:
        s = task.payload["scenario"]
        return {"scenario": task.payload["label"], "algorithm": s["guidance"]["law"],
                "seed": s["seed"], **task.payload.get("labels", {})}  # fmt: skip

    rows = run_tasks(
        plan.tasks, run_formation_task, RunStore(out), workers=workers, scheduler=scheduler,
        progress=not quiet, row_defaults=defaults,
    )  # fmt: skip
    cmp = summarise_formations(rows, plan.algorithms, plan.group_keys)
    md = formation_markdown(cmp)
    write_rows_csv(cmp.rows, out / "runs.csv")
    write_text(out / "summary.md", "# flocking compare (formations)\n\n" + md)
    return cmp, md, ["runs.jsonl", "runs.csv", "summary.md"]


def compare_formations_command(
    specs, laws, seeds, folder, overrides, workers, scheduler, quiet, grid_points=None
) -> int:
    """``flocking compare`` or ``sweep`` of formation scenarios: every law on the same
    scenarios and seeds, written into ``folder`` (see :class:`flocking.runs.kinds.RunKind`)."""
    from flocking.base.errors import warn
    from flocking.base.outdir import writing_folder
    from flocking.experiments.cli import check_scheduler
    from flocking.runs.io import write_marker

    plan = plan_formation_comparison(specs, laws, seeds, overrides, grid_points)
    check_scheduler(scheduler)
    with writing_folder(folder):
        cmp, md, written = execute_formations(plan, folder, workers, scheduler, quiet, warn)
        write_marker(folder, written)
    print(md)
    print(f"\nwrote {folder}/{', '.join([*written, 'complete.json'])}")
    failed = cmp.failed
    if failed:
        warn(f"{len(failed)} of {len(cmp.rows)} runs raised; see {folder}/runs.jsonl")
    return 1 if failed and len(failed) == len(cmp.rows) else 0
