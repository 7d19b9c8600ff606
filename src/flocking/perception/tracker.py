"""Sphere tracks over frames: association, fusion, confirmation, dropping.

Each frame's estimates (:class:`~flocking.perception.detector.SphereEstimate`) are matched to
tracks greedily by centre distance, nearest first, within the gate
``max(gate, 3 sqrt(sigma_track^2 + sigma_est^2))``. A matched track fuses the estimate by
inverse variance,

    c <- (c / s_t^2 + c_e / s_e^2) / (1 / s_t^2 + 1 / s_e^2),   1 / s^2 <- 1 / s_t^2 + 1 / s_e^2,

(the same for the radius), with the track's variance floored at ``floor^2`` so that it keeps
following. An unmatched estimate opens a new track. A track is *confirmed* once it was matched
in ``confirm`` of the last ``window`` frames.

A track is *dropped* after ``drop_after`` frames in a row in which the detector could have
seen it and did not, or ``memory`` seconds after it was last matched. A frame counts as such a
miss only when the detector measured in it (it had the parallax it needs:
``SphereDetector.measured``; a hovering camera sees nothing and proves nothing) and the track
is *visible*: its centre no farther than ``max_range`` (the detector discards farther spheres)
and its whole silhouette, the cone of half-angle ``asin(R / D)`` about the line of sight at
centre distance ``D``, at least ``border`` px inside the image. A sphere whose silhouette the
image's edge cuts, or one so close that it fills the image, gives the detector a truncated
blob or wrong flow, and no estimate: that is no evidence that it is gone (issue 19: the
spheres left the image through its bottom edge at 1.5-2 m, every tracker that held them
counted misses with their centres still in the image and dropped them, and a vehicle whose
own camera had not seen them flew into one). That benefit of the doubt goes to *established*
tracks only, matched in at least ``established`` frames: a younger track (a phantom is
mostly a few frames of spurious flow) is missed in every measured frame that has its centre
in the image and no estimate for it.

A track whose predicted silhouette is not wholly visible (as above) fuses a matched estimate
with the estimate's centre sigma raised to at least ``cut_sigma`` times the track's radius, and
its radius sigma to at least half that **(choice)**: the blob of a cut silhouette may be any
part of the disc, so its centre can be off by about the radius (issue 19: fused at face value,
such estimates pulled the tracks of spheres passing beside the path or close ahead towards the
image centre, and a track keeps its last estimate while the sphere is out of view: the centre
error's 90th percentile within 2 m was 0.40 m). The estimate still counts as a hit (a track
that matched no estimate would be refuted by nothing, and would not follow at all).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from flocking.model.obstacles import Obstacles
from flocking.perception.camera import CameraSpec, project
from flocking.perception.detector import DetectorParams, SphereDetector, SphereEstimate


@dataclass(frozen=True)
class TrackerParams:
    """See the module docstring; lengths [m], times [s], counts [frames]."""

    gate: float = 0.6
    confirm: int = 3
    window: int = 5
    drop_after: int = 10
    memory: float = 5.0
    floor: float = 0.05
    max_range: float = DetectorParams.max_range  # the detector discards farther spheres
    border: float = 2.0
    established: int = 10
    cut_sigma: float = 1.0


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
    matched: int = 1  # frames matched in all


class SphereTracker:
    """Keeps :class:`Track` s from per-frame estimates (module docstring)."""

    def __init__(self, spec: CameraSpec, params: TrackerParams | None = None) -> None:
        self.spec = spec
        self.params = params or TrackerParams()
        self.tracks: list[Track] = []
        self._next = 0

    def update(
        self,
        t: float,
        estimates: list[SphereEstimate],
        pos: np.ndarray,
        att: np.ndarray,
        measured: bool = True,
    ) -> list[Track]:
        """Fold in one frame's estimates; the confirmed tracks after it.

        Parameters
        ----------
        t : float, [s]
            Frame time.
        estimates : list of SphereEstimate
        pos : (3,) ndarray, [m]
            The camera's position at the frame time (its estimate).
        att : (4,) ndarray
            Its attitude.
        measured : bool
            Whether the detector measured in this frame (``SphereDetector.measured``): only
            then is a visible track that no estimate matched a miss.
        """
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
            tr = self.tracks[i]
            self._fuse(tr, estimates[j], t, not self.visible(tr.center, tr.radius, pos, att))
        for i, tr in enumerate(self.tracks):
            if i not in used_t:
                tr.hits.append(False)
                if measured and self._missed(tr, pos, att):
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

    def _fuse(self, tr: Track, e: SphereEstimate, t: float, cut: bool) -> None:
        fl = self.params.floor
        sc, sr = e.sigma_center, e.sigma_radius
        if cut:  # a cut silhouette: its blob may be any part of the disc (module docstring)
            sc = max(sc, self.params.cut_sigma * tr.radius)
            sr = max(sr, 0.5 * self.params.cut_sigma * tr.radius)
        for attr, sattr, val, sv in (
            ("center", "sigma_center", e.center, sc),
            ("radius", "sigma_radius", e.radius, sr),
        ):
            wt = 1.0 / getattr(tr, sattr) ** 2
            we = 1.0 / max(sv, 1e-3) ** 2
            setattr(tr, attr, (getattr(tr, attr) * wt + val * we) / (wt + we))
            setattr(tr, sattr, max(1.0 / math.sqrt(wt + we), fl))
        tr.ttc = e.ttc
        tr.last_seen = t
        tr.hits.append(True)
        tr.misses_in_view = 0
        tr.matched += 1

    def _missed(self, tr: Track, pos: np.ndarray, att: np.ndarray) -> bool:
        """Whether a measured frame with no estimate for ``tr`` is a miss (module docstring)."""
        if tr.matched >= self.params.established:
            return self.visible(tr.center, tr.radius, pos, att)
        uv, z = project(self.spec, pos, att, tr.center[None, :])
        u, v = uv[0]
        return bool(z[0] > 0 and 0 <= u < self.spec.width and 0 <= v < self.spec.height)

    def visible(self, center: np.ndarray, radius: float, pos: np.ndarray, att: np.ndarray) -> bool:
        """Whether the detector could see a sphere here from this pose (module docstring):
        centre within ``max_range``, the whole silhouette ``border`` px inside the image.

        Parameters
        ----------
        center : (3,) ndarray, [m]
        radius : float, [m]
        pos : (3,) ndarray, [m]
        att : (4,) ndarray
        """
        spec, prm = self.spec, self.params
        rel = np.asarray(center, dtype=float) - np.asarray(pos, dtype=float)
        dist = float(np.linalg.norm(rel))
        if not radius < dist <= prm.max_range:
            return False
        u = rel / dist
        # silhouette: rays at asin(R / D) from u, round the line of sight
        e1 = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        sa = radius / dist
        ca = math.sqrt(1.0 - sa * sa)
        phi = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
        rays = ca * u + sa * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        uv, z = project(spec, np.zeros(3), att, rays)
        b = prm.border
        return bool(
            np.all(z > 0)
            and np.all(uv[:, 0] >= b)
            and np.all(uv[:, 0] <= spec.width - 1 - b)
            and np.all(uv[:, 1] >= b)
            and np.all(uv[:, 1] <= spec.height - 1 - b)
        )


def detect_and_track(
    detector: SphereDetector,
    tracker: SphereTracker,
    t: float,
    image: np.ndarray,
    pos: np.ndarray,
    att: np.ndarray,
    vel: np.ndarray,
) -> tuple[list[SphereEstimate], list[Track]]:
    """One camera frame through its detector and tracker, as every loop runs them (the
    simulator's :class:`~flocking.perception.fleet.CameraFleet`, the station's video link and
    ``benchmarks/bench_perception.py``): the tracker is told whether the detector measured in
    this frame (``SphereDetector.measured``), so that a frame without parallax is no miss.

    Parameters
    ----------
    detector : SphereDetector
    tracker : SphereTracker
    t : float, [s]
        Frame time.
    image : (H, W) uint8 ndarray
    pos : (3,) ndarray, [m]
        Position estimate at the frame time.
    att : (4,) ndarray
        Attitude at the frame time.
    vel : (3,) ndarray, [m/s]
        World velocity at the frame time.

    Returns
    -------
    estimates : list of SphereEstimate
        The detector's spheres in this frame.
    confirmed : list of Track
        The tracker's confirmed tracks after it.
    """
    estimates = detector.update(t, image, pos, att, vel)
    confirmed = tracker.update(t, estimates, pos, att, detector.measured)
    return estimates, confirmed


__all__ = ["SphereTracker", "Track", "TrackerParams", "detect_and_track"]
