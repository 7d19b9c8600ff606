"""The task function of comparisons and sweeps: one resolved scenario -> one row.

A task carries the fully resolved scenario itself (the TOML-shaped dictionary of
:meth:`~flocking.scenarios.schema.Scenario.to_dict`, every default filled in), never a path, so
a Dask worker needs no shared files. Its id is a hash of that dictionary, the algorithm, the
seed, the grid labels and the package version: editing a scenario file, changing a built-in or
a package default, or upgrading the package gives new ids (those runs are done again), while an
unchanged run keeps its id wherever the command is started from.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from flocking.experiments.executor import Task
from flocking.runs.io import run_metadata


def run_one(payload: dict[str, Any]) -> dict[str, Any]:
    """Run one scenario and return its metrics as a flat row.

    Parameters
    ----------
    payload : dict
        ``scenario`` (a resolved scenario dictionary), ``source`` (its name in messages),
        ``label`` (the scenario column of the row), ``labels`` (dict of extra columns, e.g.
        the grid point), ``id`` (the task id), and optionally ``save_dir`` where the run
        folder is written (for figures).

    Returns
    -------
    dict
        The metrics of :func:`flocking.model.metrics.summary` plus the labels, ``backend``,
        ``version`` and three success flags: ``safe`` (no agent ever inside an obstacle),
        ``reached`` (the run settled at the destination), ``connected`` (one component at the
        end); ``success`` is all three.
    """
    from flocking.model.metrics import success_flags
    from flocking.runs.io import save_run
    from flocking.runs.runner import run_scenario
    from flocking.scenarios import scenario_from_dict

    source = payload.get("source", "scenario")
    scenario = scenario_from_dict(payload["scenario"], source)
    result = run_scenario(scenario, source=source)
    meta = run_metadata()
    m = dict(result.metrics)
    m["scenario"] = payload.get("label", scenario.name)
    m.update(payload.get("labels", {}))
    m.update(success_flags(m))
    m.update(meta)
    if payload.get("save_dir"):
        save_run(
            Path(payload["save_dir"]),
            scenario,
            result.trajectory,
            {**result.metrics, **meta},
            id=payload.get("id"),
        )
    return m


def task_id(resolved: dict[str, Any], labels: dict[str, Any] | None = None) -> str:
    """``NAME-ALGORITHM-sSEED-DIGEST``: DIGEST hashes everything the run depends on."""
    from flocking.base.version import __version__

    key = {
        "scenario": resolved,
        "algorithm": resolved["algorithm"],
        "seed": resolved["seed"],
        "labels": labels or {},
        "version": __version__,
    }
    blob = json.dumps(key, sort_keys=True, allow_nan=False, separators=(",", ":"))
    digest = hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(resolved.get("name", "scenario")))[:40]
    return f"{name}-{resolved['algorithm']}-s{resolved['seed']}-{digest}"


def make_task(
    resolved: dict[str, Any],
    *,
    source: str,
    label: str,
    labels: dict[str, Any] | None = None,
    save_dir: str | None = None,
) -> Task:
    """A task for the resolved scenario dictionary ``resolved`` (see the module doc)."""
    tid = task_id(resolved, labels)
    payload: dict[str, Any] = {
        "scenario": resolved,
        "source": source,
        "label": label,
        "labels": dict(labels or {}),
        "id": tid,
    }
    if save_dir is not None:
        payload["save_dir"] = save_dir
    return Task(tid, payload)
