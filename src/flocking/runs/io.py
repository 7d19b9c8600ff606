"""Run folders on disk: trajectory.npz, scenario.toml, metrics.json, then complete.json.

Every file is written atomically (:mod:`flocking.base.atomic`): it is either whole or absent. The
marker ``complete.json`` is written last, after every other file of the folder, and removed
first when a folder is written again; a folder without it is partial (an interrupted or failed
command): the files it holds are whole, but they may be fewer than listed, or from an earlier
run. Rerunning the command writes the folder again.
"""

from __future__ import annotations

import json
import math
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from flocking.base.atomic import atomic_write, write_text
from flocking.base.outdir import COMPLETE, begin_folder
from flocking.model.trajectory import Trajectory
from flocking.scenarios import Scenario, write_scenario
from flocking.scenarios.schema import ScenarioError
from flocking.scenarios.toml_io import load_file

TRAJECTORY = "trajectory.npz"
SCENARIO = "scenario.toml"
METRICS = "metrics.json"
CHANNEL_PREFIX = "channel."  # extra named arrays of a trajectory, saved as channel.NAME


def _atomic(path: Path, write) -> None:
    """``write(tmp)`` then rename onto ``path`` (kept for callers of the former helper)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write(Path(path), write)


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
    """Strict JSON (no NaN tokens), written atomically."""
    write_text(Path(path), json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n")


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

    atomic_write(Path(path), write)


def load_trajectory(path: Path) -> Trajectory:
    """Read ``trajectory.npz``.

    Raises
    ------
    ScenarioError
        One line naming the file when it is truncated, not an npz, or lacks an array.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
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
    except KeyError as exc:
        raise ScenarioError(f"{path}: no array {exc}; not a flocking trajectory") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ScenarioError(f"{path}: unreadable trajectory ({reason})") from None


def write_marker(out: Path, files: list[str], **extra: Any) -> None:
    """Write ``complete.json`` last: the files of the folder, the version and ``extra``."""
    from flocking.base.version import __version__

    marker = {
        "complete": True,
        "files": sorted(files),
        "version": __version__,
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        **extra,
    }
    write_json(marker, Path(out) / COMPLETE)


def read_marker(out: Path) -> dict[str, Any] | None:
    """The folder's ``complete.json``, or None when it is absent or unreadable."""
    try:
        data = json.loads((Path(out) / COMPLETE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("complete") is True else None


def save_run(
    out: Path,
    scenario: Scenario,
    traj: Trajectory,
    metrics: dict[str, Any],
    *,
    complete: bool = True,
    **marker: Any,
) -> None:
    """Write a run folder: the resolved scenario first, so that any run can be redone.

    With ``complete`` (default) the marker follows; pass False when more files (figures) are
    still to come, then call :func:`write_marker`.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    begin_folder(out)
    write_scenario(scenario, out / SCENARIO)
    save_trajectory(traj, out / TRAJECTORY)
    write_json(metrics, out / METRICS)
    if complete:
        write_marker(out, [SCENARIO, TRAJECTORY, METRICS], **marker)


def load_run(folder: Path) -> tuple[Scenario, Trajectory, dict[str, Any]]:
    """Read a run folder written by :func:`save_run`.

    Raises
    ------
    ScenarioError
        One line naming what is missing or broken.
    """
    folder = Path(folder)
    if not folder.is_dir():
        what = "no such folder" if not folder.exists() else "not a folder"
        raise ScenarioError(f"{folder}: {what}; give a `flocking run` folder")
    for name in (SCENARIO, TRAJECTORY):
        if not (folder / name).is_file():
            raise ScenarioError(f"{folder}: no {name}; is this a `flocking run` folder?")
    metrics: dict[str, Any] = {}
    if (folder / METRICS).is_file():
        try:
            metrics = json.loads((folder / METRICS).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ScenarioError(f"{folder / METRICS}: unreadable ({exc})") from None
    return load_file(folder / SCENARIO), load_trajectory(folder / TRAJECTORY), metrics


def run_metadata() -> dict[str, str]:
    """``backend`` (numpy or numba) and ``version`` (of this package), recorded with every run."""
    from flocking.base.version import __version__
    from flocking.core.compiled import resolve_backend

    return {"backend": resolve_backend(None), "version": __version__}
