"""Sphere tracks over frames: association, fusion, confirmation, dropping.

Each frame's estimates (:class:`~flocking.perception.detector.SphereEstimate`) are matched to
tracks greedily by centre distance, nearest first, within the gate
``max(gate, 3 sqrt(sigma_track^2 + sigma_est^2))``. A matched track fuses the estimate by
inverse variance,

    c <- (c / s_t^2 + c_e / s_e^2) / (1 / s_t^2 + 1 / s_e^2),   1 / s^2 <- 1 / s_t^2 + 1 / s_e^2,

(the same for the radius), with the track's variance floored at ``floor^2`` so that it keeps
following. An unmatched estimate opens a new track. A track is *confirmed* once it was matched
in ``confirm`` of the last ``window`` frames, and *dropped* after ``drop_after`` frames in a row
in which it should have been seen (its centre in the image, its silhouette smaller than the
image) and was not, or ``memory`` seconds after it was last seen at all (out of view).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from flocking.model.obstacles import Obstacles
from flocking.perception.camera import CameraSpec, project
from flocking.perception.detector import SphereEstimate


@dataclass(frozen=True)
class TrackerParams:
    """See the module docstring; lengths [m], times [s], counts [frames]."""

    gate: float = 0.6
    confirm: int = 3
    window: int = 5
    drop_after: int = 10
    memory: float = 5.0
    floor: float = 0.05


@dataclass
class Track:
    """One tracked sphere (world ENU)."""

    ident: int
    center: np.ndarray
    radius: float
    sigma_center: float
    sigma_radius: float
    ttc: float
    last_seen: float
    hits: deque = field(default_factory=lambda: deque(maxlen=5))
    misses_in_view: int = 0
    confirmed: bool = False


class SphereTracker:
    """Keeps :class:`Track` s from per-frame estimates (module docstring)."""

    def __init__(self, spec: CameraSpec, params: TrackerParams | None = None) -> None:
        self.spec = spec
        self.params = params or TrackerParams()
        self.tracks: list[Track] = []
        self._next = 0

    def update(
        self, t: float, estimates: list[SphereEstimate], pos: np.ndarray, att: np.ndarray
    ) -> list[Track]:
        """Fold in one frame's estimates (taken at pose ``pos``, ``att``); the confirmed
        tracks after it."""
        prm = self.params
        pairs = []
        for i, tr in enumerate(self.tracks):
            for j, e in enumerate(estimates):
                d = float(np.linalg.norm(tr.center - e.center))
                gate = max(prm.gate, 3.0 * math.hypot(tr.sigma_center, e.sigma_center))
                if d <= gate:
                    pairs.append((d, i, j))
        used_t, used_e = set(), set()
        for _, i, j in sorted(pairs):
            if i in used_t or j in used_e:
                continue
            used_t.add(i)
            used_e.add(j)
            self._fuse(self.tracks[i], estimates[j], t)
        for i, tr in enumerate(self.tracks):
            if i not in used_t:
                tr.hits.append(False)
                if self._in_view(tr, pos, att):
                    tr.misses_in_view += 1
        for j, e in enumerate(estimates):
            if j not in used_e:
                tr = Track(self._next, e.center.copy(), e.radius, max(e.sigma_center, prm.floor),
                           max(e.sigma_radius, prm.floor), e.ttc, t,
                           deque(maxlen=prm.window))  # fmt: skip
                tr.hits.append(True)
                self._next += 1
                self.tracks.append(tr)
        for tr in self.tracks:
            if sum(tr.hits) >= prm.confirm:
                tr.confirmed = True
        self.tracks = [
            tr for tr in self.tracks
            if tr.misses_in_view < prm.drop_after and t - tr.last_seen <= prm.memory
        ]  # fmt: skip
        return self.confirmed()

    def confirmed(self) -> list[Track]:
        """The tracks confirmed now."""
        return [tr for tr in self.tracks if tr.confirmed]

    def obstacles(self) -> Obstacles:
        """The confirmed tracks as 3D spheres for the guidance."""
        conf = self.confirmed()
        return Obstacles.from_lists(3, [(list(tr.center), tr.radius) for tr in conf])

    def _fuse(self, tr: Track, e: SphereEstimate, t: float) -> None:
        fl = self.params.floor
        for attr, sattr, val, sv in (
            ("center", "sigma_center", e.center, e.sigma_center),
            ("radius", "sigma_radius", e.radius, e.sigma_radius),
        ):
            wt = 1.0 / getattr(tr, sattr) ** 2
            we = 1.0 / max(sv, 1e-3) ** 2
            setattr(tr, attr, (getattr(tr, attr) * wt + val * we) / (wt + we))
            setattr(tr, sattr, max(1.0 / math.sqrt(wt + we), fl))
        tr.ttc = e.ttc
        tr.last_seen = t
        tr.hits.append(True)
        tr.misses_in_view = 0

    def _in_view(self, tr: Track, pos: np.ndarray, att: np.ndarray) -> bool:
        uv, z = project(self.spec, pos, att, tr.center[None, :])
        if z[0] <= tr.radius:
            return False
        r_px = self.spec.focal * tr.radius / z[0]
        u, v = uv[0]
        return bool(
            0 <= u < self.spec.width and 0 <= v < self.spec.height and r_px < 0.4 * self.spec.width
        )


__all__ = ["SphereTracker", "Track", "TrackerParams"]
