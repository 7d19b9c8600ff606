"""A recorded run folder as the page sees it: what it is, its obstacles and metrics, and its
frames in chunks (a sample of the agents when there are too many to draw).

Three kinds of folder: a flocking run (``flocking run``), a formation run (``flocking
formation``) and a flight (``flocking gcs``; the formation layout plus ``flight.tlog``). Each
must be whole: ``complete.json`` is written last (see :mod:`flocking.runs.io`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from flocking.base.errors import UsageError
from flocking.ui.frames import NpzFrames

#: Most agents drawn per frame; a larger run draws a fixed random sample of this many.
MAX_DRAWN = 10_000
#: Frames per chunk the page asks for.
CHUNK = 32
FORMATION_KINDS = ("formation", "flight")


def _scalars(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """The numbers, strings and booleans of ``metrics`` (nested keys joined by dots)."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        if isinstance(v, dict):
            out.update(_scalars(v, f"{prefix}{k}."))
        elif v is None or isinstance(v, (bool, str)):
            out[prefix + k] = v
        elif isinstance(v, (int, float)):
            out[prefix + k] = v if math.isfinite(v) else None
    return out


class RunSource:
    """One run folder, opened for the page.

    Parameters
    ----------
    folder : Path
    max_drawn : int
        Agents drawn per frame at most (a seeded random sample of a larger run).

    Raises
    ------
    UsageError
        The folder is missing, not a run folder, or incomplete (no ``complete.json``).
    ScenarioError
        Its scenario or trajectory is unreadable.
    """

    def __init__(self, folder: Path, max_drawn: int = MAX_DRAWN):
        from flocking.runs.io import METRICS, SCENARIO, TRAJECTORY, read_marker

        folder = Path(folder)
        self.folder = folder
        if not folder.is_dir():
            what = "no such folder" if not folder.exists() else "not a folder"
            raise UsageError("RUN_DIR", f"{folder}: {what}; give a run folder")
        for name in (SCENARIO, TRAJECTORY):
            if not (folder / name).is_file():
                raise UsageError(
                    "RUN_DIR", f"{folder}: no {name}; not a run folder (flocking run, formation "
                    "or gcs)"
                )  # fmt: skip
        marker = read_marker(folder)
        if marker is None:
            raise UsageError(
                "RUN_DIR", f"{folder}: incomplete (no complete.json): the command that wrote it "
                "was interrupted or failed; run it again"
            )  # fmt: skip
        self.kind = str(marker.get("kind", "flocking"))
        self.metrics: dict[str, Any] = {}
        if (folder / METRICS).is_file():
            try:
                self.metrics = json.loads((folder / METRICS).read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise UsageError("RUN_DIR", f"{folder / METRICS}: unreadable ({exc})") from None
        self.name, self.obstacles = self._scenario(folder / SCENARIO)
        self._open(folder / TRAJECTORY, max_drawn)

    def _scenario(self, path: Path) -> tuple[str, dict[str, list]]:
        if self.kind in FORMATION_KINDS:
            from flocking.formation.builtin_scenarios import load_formation

            s = load_formation(str(path))
            spheres = [(list(c), float(r)) for c, r in s.spheres]
            return s.name, {"spheres": spheres, "walls": []}
        from flocking.scenarios.toml_io import load_file

        s = load_file(path)
        spheres = [(list(map(float, o.center)), float(o.radius)) for o in s.spheres]
        walls = [(list(map(float, w.point)), list(map(float, w.normal))) for w in s.walls]
        return s.name, {"spheres": spheres, "walls": walls}

    def _open(self, path: Path, max_drawn: int) -> None:
        from flocking.scenarios.schema import ScenarioError

        try:
            with np.load(path, allow_pickle=False) as z:
                files = set(z.files)
                self.t = np.asarray(z["t"], dtype=float)
                self.target = z["target_q"] if "target_q" in files else None
            self._q = NpzFrames(path, "q")
            self._case = NpzFrames(path, "case") if "case" in files else None
        except KeyError as exc:
            raise ScenarioError(f"{path}: no array {exc}; not a flocking trajectory") from None
        except (OSError, ValueError, EOFError) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise ScenarioError(f"{path}: unreadable trajectory ({reason})") from None
        T, n, dim = self._q.shape
        if len(self.t) != T or dim not in (2, 3):
            raise ScenarioError(f"{path}: q is {self._q.shape}, t has {len(self.t)} frames")
        self.n, self.dim = n, dim
        if n > max_drawn:
            rng = np.random.default_rng(0)
            self.drawn = np.sort(rng.choice(n, size=max_drawn, replace=False))
        else:
            self.drawn = np.arange(n)
        self.colour = (
            "case" if self._case is not None else "vehicle" if self.kind in FORMATION_KINDS
            else "one"
        )  # fmt: skip

    @property
    def sampled(self) -> bool:
        """Whether only a sample of the agents is drawn."""
        return len(self.drawn) < self.n

    def describe(self) -> dict[str, Any]:
        """What the page needs before the first frame (JSON-ready)."""
        from flocking.algorithms.fmoa_cases import CASE_NAMES

        first, last = self.frames_array(0, 1)[0][0], self.frames_array(len(self.t) - 1, 1)[0][0]
        return {
            "folder": str(self.folder),
            "name": self.name,
            "kind": self.kind,
            "n": self.n,
            "dim": self.dim,
            "drawn": len(self.drawn),
            "sampled": self.sampled,
            "frames": len(self.t),
            "t": [float(x) for x in self.t],
            "chunk": CHUNK,
            "colour": self.colour,
            "cases": {int(k): v for k, v in CASE_NAMES.items()},
            "obstacles": self.obstacles,
            "target": None if self.target is None else self.target[:, :2].tolist(),
            "metrics": _scalars(self.metrics),
            "bounds": _bounds(np.concatenate([first, last])),
        }

    def frames_array(self, start: int, count: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Drawn agents' positions ``(count, drawn, dim)`` float32 [m] and FMOA cases
        ``(count, drawn)`` int8 (None when the run has none)."""
        q = self._q.read(start, count)[:, self.drawn].astype(np.float32)
        case = None
        if self._case is not None:
            case = self._case.read(start, count)[:, self.drawn].astype(np.int8)
        return q, case

    def chunk_bytes(self, k: int) -> bytes:
        """Chunk ``k``: float32 positions, then (with cases) int8 cases, little-endian."""
        q, case = self.frames_array(k * CHUNK, CHUNK)
        data = q.astype("<f4").tobytes()
        if case is not None:
            data += case.tobytes()
        return data

    def close(self) -> None:
        """Close the trajectory file."""
        self._q.close()
        if self._case is not None:
            self._case.close()


def _bounds(q: np.ndarray) -> list[float] | None:
    ok = np.isfinite(q).all(axis=1)
    if not ok.any():
        return None
    lo, hi = q[ok, :2].min(axis=0), q[ok, :2].max(axis=0)
    return [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])]


def open_runs(folders: list[str]) -> list[RunSource]:
    """Every folder opened (all checked before any server starts); a bad one raises."""
    runs: list[RunSource] = []
    try:
        for f in folders:
            if not str(f).strip():
                raise UsageError("RUN_DIR", "empty; give a run folder")
            runs.append(RunSource(Path(f)))
    except BaseException:
        for r in runs:
            r.close()
        raise
    return runs
