"""The recorded result of one simulation run: a plain data object."""

from __future__ import annotations

from dataclasses import dataclass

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
    case : (T, n) ndarray of int8 or None
        The law's per-agent case code at each frame (FMOA: see ``flocking.algorithms.fmoa.Case``).
    target_q : (T, dim) ndarray or None, [m]
        Position of the gamma-agent at each frame.
    target_p : (T, dim) ndarray or None, [m/s]
    stop_reason : str
        ``"settled"`` or ``"duration"``.
    dt : float, [s]
        Integration step.
    min_clearance_steps : (n,) ndarray, [m]
        Each agent's smallest clearance to an obstacle surface over every step (not only the
        recorded frames); ``inf`` when it never came within 10 m of one.
    inside_steps : (n,) ndarray of int
        Steps each agent spent inside an obstacle.
    """

    t: FloatArray
    q: FloatArray
    p: FloatArray
    path: FloatArray
    case: NDArray[np.int8] | None
    target_q: FloatArray | None
    target_p: FloatArray | None
    stop_reason: str
    dt: float
    min_clearance_steps: FloatArray
    inside_steps: NDArray[np.int64]

    @property
    def n_frames(self) -> int:
        return self.t.shape[0]

    @property
    def n(self) -> int:
        return self.q.shape[1]

    @property
    def dim(self) -> int:
        return self.q.shape[2]
