"""The recorded result of one simulation run: a plain data object."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Trajectory:
    """Recorded frames of a run.

    Attributes
    ----------
    t : (T,) ndarray, [s]
    q : (T, n, dim) ndarray, [m]
    p : (T, n, dim) ndarray, [m/s]
    path : (T, n) ndarray, [m]
        Distance each agent has travelled since ``t = 0``, summed every step
        (``sum_k ||p_{k+1}|| dt``), so it does not depend on the recording interval.
    labels : (T, n) ndarray of int8 or None
        The law's per-agent label at each frame (FMOA: its case, see
        :class:`flocking.algorithms.fmoa_cases.Case`); named by ``label_names``.
    target_q : (T, dim) or (T, n, dim) ndarray, or None, [m]
        Position of the destination at each frame (one per agent for per-agent destinations).
    target_p : (T, dim) or (T, n, dim) ndarray, or None, [m/s]
    stop_reason : str
        ``"settled"`` or ``"duration"``.
    dt : float, [s]
        Integration step.
    min_clearance_steps : (n,) ndarray, [m]
        Each agent's smallest clearance to an obstacle surface over every step (not only the
        recorded frames); ``inf`` when it never came within 10 m of one.
    inside_steps : (n,) ndarray of int
        Steps each agent spent inside an obstacle.
    label_names : dict of int to str
        What each label code means (empty when the law gives none).
    channels : dict of str to ndarray
        Extra per-frame arrays, each with the frame axis first, e.g. ``goal_q`` (T, n, dim) [m]
        (the navigation target's track), a plant's attitude or rotor speeds, estimated positions.
        :mod:`flocking.runs.io` saves and loads them without knowing them.
    step_stats : dict of str to float (and ``loop``, a str)
        What was checked at every integration step (not only the recorded frames):
        ``collision_steps``, ``min_distance`` [m], ``peak_speed`` [m/s], ``peak_accel``
        [m/s^2], the safety filter's counters, and which loop stepped the run (``loop``:
        ``"compiled"`` or ``"python"``); empty for a trajectory loaded from disk.
    """

    t: FloatArray
    q: FloatArray
    p: FloatArray
    path: FloatArray
    labels: NDArray[np.int8] | None
    target_q: FloatArray | None
    target_p: FloatArray | None
    stop_reason: str
    dt: float
    min_clearance_steps: FloatArray
    inside_steps: NDArray[np.int64]
    label_names: dict[int, str] = field(default_factory=dict)
    channels: dict[str, np.ndarray] = field(default_factory=dict)
    step_stats: dict[str, Any] = field(default_factory=dict)

    @property
    def case(self) -> NDArray[np.int8] | None:
        """FMOA's name for :attr:`labels`."""
        return self.labels

    @property
    def n_frames(self) -> int:
        """Number of recorded frames T."""
        return self.t.shape[0]

    @property
    def n(self) -> int:
        """Number of agents n."""
        return self.q.shape[1]

    @property
    def dim(self) -> int:
        """Space dimension (2 or 3)."""
        return self.q.shape[2]
