"""One camera, detector and tracker per vehicle, and the obstacles the fleet has seen.

The closed loop of issue 19 in the simulator: :meth:`CameraFleet.capture` renders every
vehicle's frame at once (:meth:`~flocking.perception.render.Renderer.render_many`, posed by
the true positions and attitudes) and queues it with what the vehicle reports at the frame
time (its position estimate, attitude and velocity); a frame reaches its vehicle's detector
``delay`` seconds later (the video link's latency), and is processed with that frame-time
pose. The guidance reads :meth:`CameraFleet.obstacles`: the confirmed tracks of all vehicles,
merged.

Merging **(choice)**: the confirmed tracks of all vehicles, taken most certain first (smallest
``sigma_center``); a track whose centre lies within the larger of the two radii of a merged
sphere joins it (inverse-variance mean of centre and radius, as the tracker fuses). The sphere
handed to the guidance is the fused radius plus ``margin`` plus ``inflate`` times the fused
centre sigma (the estimate's error and uncertainty spent on the safe side), the centre sigma
floored at the tracker's floor.

Everything the loop saw is kept in :class:`PerceptionLog` for the metrics
(:func:`flocking.perception.loop_metrics.perception_metrics`) and the figure.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from flocking.model.obstacles import Obstacles
from flocking.perception.camera import CameraSpec
from flocking.perception.detector import DetectorParams, SphereDetector
from flocking.perception.render import Renderer
from flocking.perception.scene import Scene
from flocking.perception.tracker import SphereTracker, TrackerParams, detect_and_track


@dataclass
class PerceptionLog:
    """What the cameras saw, frame by frame (lists; :meth:`arrays` stacks them).

    ``frames`` counts the frames processed per vehicle. Each confirmed track at each
    processed frame is one row: frame time ``t`` [s], time it was processed ``t_seen`` [s]
    (``t + delay``), ``vehicle``, track ``ident`` (per vehicle), ``center`` (3,) [m],
    ``radius`` [m], ``sigma`` [m] (centre), and the vehicle's true position ``q_true`` (3,)
    and true velocity ``p_true`` (3,) at the frame time (for the judged figures only; the
    detector never sees them). ``merged`` holds ``(t, centers (k, 3), radii (k,))`` of what
    the guidance was given, each time it changed.
    """

    frames: list[int] = field(default_factory=list)
    t: list[float] = field(default_factory=list)
    t_seen: list[float] = field(default_factory=list)
    vehicle: list[int] = field(default_factory=list)
    ident: list[int] = field(default_factory=list)
    center: list[np.ndarray] = field(default_factory=list)
    radius: list[float] = field(default_factory=list)
    sigma: list[float] = field(default_factory=list)
    q_true: list[np.ndarray] = field(default_factory=list)
    p_true: list[np.ndarray] = field(default_factory=list)
    merged: list[tuple[float, np.ndarray, np.ndarray]] = field(default_factory=list)

    def last_estimates(self) -> list[tuple[np.ndarray, float]]:
        """``(centre (3,), radius)`` [m] of each confirmed track, its last estimate."""
        last: dict[tuple[int, int], int] = {}
        for row, key in enumerate(zip(self.vehicle, self.ident, strict=True)):
            last[key] = row
        return [(self.center[r], self.radius[r]) for r in last.values()]

    def arrays(self) -> dict[str, np.ndarray]:
        """The rows as arrays: ``t``, ``t_seen``, ``radius``, ``sigma`` (k,), ``vehicle``,
        ``ident`` (k,) int, ``center``, ``q_true``, ``p_true`` (k, 3)."""
        out = {}
        for name in ("t", "t_seen", "radius", "sigma"):
            out[name] = np.array(getattr(self, name), dtype=float)
        for name in ("vehicle", "ident"):
            out[name] = np.array(getattr(self, name), dtype=int)
        for name in ("center", "q_true", "p_true"):
            out[name] = np.array(getattr(self, name), dtype=float).reshape(-1, 3)
        return out


@dataclass(frozen=True)
class _Queued:
    due: float
    t: float
    images: list[np.ndarray]
    q_est: np.ndarray
    att: np.ndarray
    vel: np.ndarray
    q_true: np.ndarray
    p_true: np.ndarray
    active: np.ndarray


def merge_confirmed(
    tracks: list, floor: float, margin: float, inflate: float
) -> tuple[np.ndarray, np.ndarray]:
    """The confirmed tracks of all vehicles merged into spheres for the guidance (module
    docstring: most certain first, a track within the larger radius of a merged sphere joins
    it, inverse-variance means; radius + ``margin`` + ``inflate`` sigma of the centre).

    Parameters
    ----------
    tracks : list of Track
        Anything with ``center`` (3,) [m], ``radius``, ``sigma_center``, ``sigma_radius`` [m].
    floor : float, [m]
        Least sigma counted.

    Returns
    -------
    centers : (k, 3) ndarray, [m]
    radii : (k,) ndarray, [m]
    """
    tracks = sorted(tracks, key=lambda tr: tr.sigma_center)
    groups: list[list] = []  # [centre, radius, w_centre, w_radius]
    for tr in tracks:
        wc = 1.0 / max(tr.sigma_center, floor) ** 2
        wr = 1.0 / max(tr.sigma_radius, floor) ** 2
        for g in groups:
            if np.linalg.norm(g[0] - tr.center) <= max(g[1], tr.radius):
                g[0] = (g[0] * g[2] + tr.center * wc) / (g[2] + wc)
                g[1] = (g[1] * g[3] + tr.radius * wr) / (g[3] + wr)
                g[2] += wc
                g[3] += wr
                break
        else:
            groups.append([np.array(tr.center, float), float(tr.radius), wc, wr])
    centers = np.array([g[0] for g in groups]).reshape(-1, 3)
    radii = np.array([g[1] + margin + inflate / math.sqrt(g[2]) for g in groups])
    return centers, radii


class CameraFleet:
    """A camera, a :class:`SphereDetector` and a :class:`SphereTracker` on each of ``n``
    vehicles (module docstring).

    Parameters
    ----------
    spec : CameraSpec
    scene : Scene
        The true scene (room and spheres) the cameras render; the detectors know only its
        planes.
    n : int
        Vehicles.
    rng : numpy.random.Generator
        The cameras' gray noise.
    delay : float, [s]
        Video latency: a frame reaches its detector this long after it was taken (>= 0).
    inflate : float
        Sigmas of the centre added to each merged radius.
    margin : float, [m]
        Added to each merged radius as well.
    detector, tracker : DetectorParams, TrackerParams, optional
    """

    def __init__(
        self,
        spec: CameraSpec,
        scene: Scene,
        n: int,
        rng: np.random.Generator,
        delay: float = 0.0,
        inflate: float = 1.0,
        margin: float = 0.0,
        detector: DetectorParams | None = None,
        tracker: TrackerParams | None = None,
    ) -> None:
        if not (math.isfinite(delay) and delay >= 0):
            raise ValueError(f"delay: must be >= 0 s, got {delay!r}")
        self.spec = spec
        self.n = int(n)
        self.rng = rng
        self.delay = float(delay)
        self.inflate = float(inflate)
        self.margin = float(margin)
        self.renderer = Renderer(spec, scene)
        room = scene.planes_only()
        self.detectors = [SphereDetector(spec, room, detector) for _ in range(self.n)]
        self.trackers = [SphereTracker(spec, tracker) for _ in range(self.n)]
        self.floor = self.trackers[0].params.floor
        self.queue: deque[_Queued] = deque()
        self.log = PerceptionLog(frames=[0] * self.n)
        self._obstacles = Obstacles.none(3)

    @property
    def period(self) -> float:
        """Time between frames, ``1 / fps`` [s]."""
        return 1.0 / self.spec.fps

    def capture(
        self,
        t: float,
        q_true: np.ndarray,
        att: np.ndarray,
        q_est: np.ndarray,
        vel: np.ndarray,
        p_true: np.ndarray,
        active: np.ndarray | None = None,
    ) -> None:
        """Take every vehicle's frame at ``t`` [s] and process the frames now due.

        Parameters
        ----------
        q_true : (n, 3) ndarray, [m]
            True positions (pose the cameras).
        att : (n, 4) ndarray
            True attitudes (pose the cameras; the detector is given them too, as the
            vehicles' attitude estimates).
        q_est : (n, 3) ndarray, [m]
            Position estimates (what the detector is given).
        vel : (n, 3) ndarray, [m/s]
            Reported velocities (what the detector is given).
        p_true : (n, 3) ndarray, [m/s]
            True velocities (kept in the log for the judged figures).
        active : (n,) bool ndarray, optional
            Vehicles whose video still arrives (a lost vehicle's does not).
        """
        frames = self.renderer.render_many(t, q_true, att, self.rng)
        ok = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        self.queue.append(
            _Queued(float(t) + self.delay, float(t), [f.image for f in frames],
                    np.array(q_est, float), np.array(att, float), np.array(vel, float),
                    np.array(q_true, float), np.array(p_true, float), ok.copy())
        )  # fmt: skip
        self.process(t)

    def process(self, now: float) -> None:
        """Run the detectors on every queued frame due by ``now`` [s], oldest first."""
        changed = False
        while self.queue and self.queue[0].due <= now + 1e-9:
            fr = self.queue.popleft()
            for i in np.flatnonzero(fr.active):
                _, conf = detect_and_track(self.detectors[i], self.trackers[i], fr.t,
                                           fr.images[i], fr.q_est[i], fr.att[i],
                                           fr.vel[i])  # fmt: skip
                self.log.frames[i] += 1
                for tr in conf:
                    self._row(fr, int(i), tr)
            changed = True
        if changed:
            self._merge(now)

    def _row(self, fr: _Queued, i: int, tr) -> None:
        lg = self.log
        lg.t.append(fr.t)
        lg.t_seen.append(fr.due)
        lg.vehicle.append(i)
        lg.ident.append(tr.ident)
        lg.center.append(np.array(tr.center))
        lg.radius.append(float(tr.radius))
        lg.sigma.append(float(tr.sigma_center))
        lg.q_true.append(fr.q_true[i])
        lg.p_true.append(fr.p_true[i])

    def _merge(self, now: float) -> None:
        tracks = [tr for trk in self.trackers for tr in trk.confirmed()]
        centers, radii = merge_confirmed(tracks, self.floor, self.margin, self.inflate)
        new = Obstacles.from_lists(
            3, [(list(c), float(r)) for c, r in zip(centers, radii, strict=True)]
        )
        if not new.same_as(self._obstacles):
            self._obstacles = new
            self.log.merged.append((float(now), centers, radii))

    def obstacles(self) -> Obstacles:
        """The merged confirmed spheres, for the guidance (module docstring)."""
        return self._obstacles


__all__ = ["CameraFleet", "PerceptionLog", "merge_confirmed"]
