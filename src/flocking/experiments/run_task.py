"""The task function of comparisons and sweeps: one scenario, one algorithm, one seed -> one row."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from flocking.experiments.executor import Task


def run_one(payload: dict[str, Any]) -> dict[str, Any]:
    """Run one scenario and return its metrics as a flat row.

    Parameters
    ----------
    payload : dict
        ``scenario`` (built-in name or file), ``algorithm``, ``seed``, ``overrides`` (list of
        ``KEY=VALUE``), ``labels`` (dict of extra columns, e.g. the grid point), and optionally
        ``save_dir`` where the run folder is written (for figures).

    Returns
    -------
    dict
        The metrics of :func:`flocking.metrics.summary` plus the labels and three success flags:
        ``safe`` (no agent ever inside an obstacle), ``reached`` (the run settled at the
        destination), ``connected`` (one component at the end); ``success`` is all three.
    """
    from flocking.io import save_run
    from flocking.runner import run_scenario
    from flocking.scenarios import load_scenario

    scenario = load_scenario(
        payload["scenario"],
        overrides=payload.get("overrides", []),
        algorithm=payload["algorithm"],
        seed=int(payload["seed"]),
    )
    result = run_scenario(scenario, source=payload["scenario"])
    m = dict(result.metrics)
    m["scenario"] = payload["scenario"]
    m.update(payload.get("labels", {}))
    m["safe"] = m["agent_steps_inside"] == 0
    m["reached"] = bool(m["settled"])
    m["connected"] = m["final_largest_component"] == 1.0
    m["success"] = m["safe"] and m["reached"] and m["connected"]
    if payload.get("save_dir"):
        save_run(Path(payload["save_dir"]), scenario, result.trajectory, result.metrics)
    return m


def make_task(payload: dict[str, Any]) -> Task:
    """A task whose id is a stable hash of its payload (so a restarted sweep finds it again)."""
    key = {k: v for k, v in payload.items() if k != "save_dir"}
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    return Task(
        f"{payload['scenario']}-{payload['algorithm']}-s{payload['seed']}-{digest}", payload
    )
