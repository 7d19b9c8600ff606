"""Run folders on disk: trajectory.npz, scenario.toml, metrics.json. Written atomically."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from flocking.scenarios import Scenario, write_scenario
from flocking.scenarios.toml_io import load_file
from flocking.trajectory import Trajectory

TRAJECTORY = "trajectory.npz"
SCENARIO = "scenario.toml"
METRICS = "metrics.json"


def _atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def jsonable(x: Any) -> Any:
    """NaN and infinities become null; numpy scalars become Python numbers."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(obj: Any, path: Path) -> None:
    _atomic(Path(path), lambda p: p.write_text(json.dumps(jsonable(obj), indent=2) + "\n"))


CHANNEL_PREFIX = "channel."  # extra named arrays of a trajectory, saved as channel.NAME


def save_trajectory(traj: Trajectory, path: Path) -> None:
    """``t (T,), q (T, n, dim), p (T, n, dim), path (T, n)``, and ``case (T, n)`` when the law
    records one, ``target_q, target_p (T, dim)`` when there is a target."""
    arrays = {
        "t": traj.t,
        "q": traj.q,
        "p": traj.p,
        "path": traj.path,
        "inside_steps": traj.inside_steps,
        "min_clearance_steps": traj.min_clearance_steps,
        "dt": np.array(traj.dt),
        "stop_reason": np.array(traj.stop_reason),
    }
    if traj.case is not None:
        arrays["case"] = traj.case
    if traj.target_q is not None:
        arrays["target_q"] = traj.target_q
        arrays["target_p"] = traj.target_p
    for name, values in traj.channels.items():
        arrays[CHANNEL_PREFIX + name] = values

    def write(p: Path) -> None:
        with open(p, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    _atomic(Path(path), write)


def load_trajectory(path: Path) -> Trajectory:
    with np.load(path) as z:
        return Trajectory(
            t=z["t"],
            q=z["q"],
            p=z["p"],
            path=z["path"],
            labels=z.get("case"),
            target_q=z.get("target_q"),
            target_p=z.get("target_p"),
            stop_reason=str(z["stop_reason"]),
            dt=float(z["dt"]),
            min_clearance_steps=z["min_clearance_steps"],
            inside_steps=z["inside_steps"],
            channels={
                k[len(CHANNEL_PREFIX) :]: z[k] for k in z.files if k.startswith(CHANNEL_PREFIX)
            },
        )


def save_run(out: Path, scenario: Scenario, traj: Trajectory, metrics: dict[str, Any]) -> None:
    """Write a run folder: the resolved scenario first, so that any run can be redone."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / SCENARIO, lambda p: write_scenario(scenario, p))
    save_trajectory(traj, out / TRAJECTORY)
    write_json(metrics, out / METRICS)


def load_run(folder: Path) -> tuple[Scenario, Trajectory, dict[str, Any]]:
    """Read a run folder written by :func:`save_run`."""
    folder = Path(folder)
    for name in (SCENARIO, TRAJECTORY):
        if not (folder / name).exists():
            raise FileNotFoundError(f"{folder}: no {name}; is this a `flocking run` folder?")
    metrics = json.loads((folder / METRICS).read_text()) if (folder / METRICS).exists() else {}
    return load_file(folder / SCENARIO), load_trajectory(folder / TRAJECTORY), metrics
