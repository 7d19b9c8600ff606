"""Result object shared by all position estimators."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Estimate"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Estimate:
    """Position of one unknown node and how it was obtained.

    Attributes
    ----------
    position : (dim,) ndarray, [m]
        Estimated position.
    method : str
        Estimator name (``"paper"``, ``"lls"``, ``"nls"``, ``"nls-soft_l1"``, ...).
    used : (n_used,) ndarray of int
        Indices (into the caller's ``anchors``) of the reference nodes whose ranges were used;
        dropped (NaN) ranges are left out.
    n_subsets : int
        Paper estimator only: number of candidate subsets, C(n_used, dim + 1).
    n_kept : int
        Paper estimator only: number of subsets in the set H (passed test (a) or (b)).
    n_kept_b : int
        Paper estimator only: how many of ``n_kept`` passed via the second test (b).
    fallback : bool
        Paper estimator only: True when no subset passed and the best-conditioned subset
        was used instead (see :func:`flocking.localization.paper_estimate`).
    subsets : (k, dim + 1) ndarray of int
        Paper estimator only: the subsets averaged into ``position`` (indices into the
        caller's ``anchors``); the single fallback subset when ``fallback`` is True.
    success : bool
        False when an iterative solver stopped without converging (see ``message``).
    message : str
        Human-readable note (solver status, fallback reason).
    """

    position: np.ndarray
    method: str
    used: np.ndarray
    n_subsets: int = 0
    n_kept: int = 0
    n_kept_b: int = 0
    fallback: bool = False
    subsets: np.ndarray = field(default_factory=lambda: np.empty((0, 0), dtype=np.intp))
    success: bool = True
    message: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _readonly(np.asarray(self.position, dtype=float)))
        object.__setattr__(self, "used", _readonly(np.asarray(self.used, dtype=np.intp)))
        object.__setattr__(self, "subsets", _readonly(np.asarray(self.subsets, dtype=np.intp)))

    @property
    def dim(self) -> int:
        """Spatial dimension, 2 or 3."""
        return int(self.position.shape[0])
