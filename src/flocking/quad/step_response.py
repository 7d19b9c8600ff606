"""Step-response figures of a recorded signal: overshoot, rise time, settling time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StepResponse:
    """Figures of a step from ``start`` to ``target``, as fractions of the step ``target-start``.

    Attributes
    ----------
    overshoot : float
        ``max(0, peak past the target) / |step|``.
    rise_time : float, [s]
        From the first crossing of 10 % to the first crossing of 90 % (NaN if never).
    settling_time : float, [s]
        First time after which the error stays within ``band`` of the step (NaN if never).
    final_error : float
        ``|y_end - target| / |step|``.
    """

    overshoot: float
    rise_time: float
    settling_time: float
    final_error: float


def step_response(
    t: np.ndarray, y: np.ndarray, start: float, target: float, band: float = 0.05
) -> StepResponse:
    """Figures of ``y(t)`` (samples (m,), times (m,) [s], step applied at ``t[0]``).

    Parameters
    ----------
    t, y : (m,) array_like
    start, target : float
    band : float
        Settling band as a fraction of the step.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    step = target - start
    if step == 0:
        raise ValueError("start and target must differ")
    frac = (y - start) / step  # 0 -> 1
    overshoot = max(0.0, float(frac.max()) - 1.0)
    i10 = np.nonzero(frac >= 0.1)[0]
    i90 = np.nonzero(frac >= 0.9)[0]
    rise = float(t[i90[0]] - t[i10[0]]) if len(i90) and len(i10) else float("nan")
    outside = np.nonzero(np.abs(frac - 1.0) > band)[0]
    if len(outside) == 0:
        settle = 0.0
    elif outside[-1] == len(t) - 1:
        settle = float("nan")
    else:
        settle = float(t[outside[-1] + 1] - t[0])
    return StepResponse(overshoot, rise, settle, float(abs(frac[-1] - 1.0)))


__all__ = ["StepResponse", "step_response"]
