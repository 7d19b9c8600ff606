"""WSN positions in the loop: the vehicles' positions as the room's range nodes estimate them.

At each update (the localization rate), ranges from every vehicle's true position to the room's
reference nodes are drawn with the ranging model (:func:`flocking.localization.simulate_ranges`)
and each vehicle's position is estimated with the chosen estimator (the paper's C(N,4)
algorithm, LLS or NLS; :func:`flocking.localization.estimate`). Between updates the last
estimate is held, as a position source at a fixed rate would be. An estimator that fails (too
few ranges received) keeps the previous estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.localization import (
    Layout,
    LocalizationError,
    RangingModel,
    estimate,
    simulate_ranges,
)

FloatArray = NDArray[np.float64]


@dataclass
class Localizer:
    """Estimated positions of n vehicles from WSN ranges.

    Attributes
    ----------
    layout : Layout
        Reference nodes and their noise ``sigma`` [m].
    method : str
        Estimator, one of :data:`flocking.localization.METHODS`.
    rate : float, [Hz]
        Updates per second.
    rng : numpy.random.Generator
    model : RangingModel
    """

    layout: Layout
    method: str
    rate: float
    rng: np.random.Generator
    model: RangingModel = field(default_factory=RangingModel)
    estimate_q: FloatArray | None = None
    next_update: float = 0.0
    last_update: float = 0.0
    updates: int = 0

    def observe(self, t: float, q_true: FloatArray) -> FloatArray:
        """The estimate valid at time ``t`` [s] for vehicles at ``q_true`` (n, 3) [m]."""
        if self.estimate_q is None or t >= self.next_update - 1e-12:
            self.estimate_q = self._estimate(q_true)
            self.last_update = t
            self.next_update = t + 1.0 / self.rate
            self.updates += 1
        return self.estimate_q

    def _estimate(self, q_true: FloatArray) -> FloatArray:
        anchors, sigmas = self.layout.anchors, self.layout.sigmas
        ranges = simulate_ranges(q_true, anchors, sigmas, self.model, self.rng).ranges
        return estimate_positions(self.method, self.layout, ranges, self.estimate_q)


def estimate_positions(
    method: str, layout: Layout, ranges: FloatArray, previous: FloatArray | None = None
) -> FloatArray:
    """Each vehicle's position from its ranges to the reference nodes (shared by the
    simulator's :class:`Localizer` and the ground station).

    Parameters
    ----------
    method : str
        One of :data:`flocking.localization.METHODS`.
    layout : Layout
    ranges : (n, m) ndarray, [m]
        Per vehicle, the range to each node; NaN where not received.
    previous : (n, 3) ndarray or None, [m]
        The estimates held so far.

    Returns
    -------
    (n, 3) ndarray, [m]
        The new estimates; where the estimator fails (too few ranges), the previous one, or
        NaN when there is none.
    """
    ranges = np.atleast_2d(np.asarray(ranges, dtype=float))
    n = ranges.shape[0]
    out = np.full((n, layout.dim), np.nan) if previous is None else np.array(previous, float)
    anchors, sigmas = layout.anchors, layout.sigmas
    for i in range(n):  # 6 vehicles at 10 Hz: the estimators solve one at a time
        try:
            position = estimate(method, anchors, ranges[i], sigmas).position
        except LocalizationError:
            continue
        if np.all(np.isfinite(position)):
            out[i] = position
    return out
