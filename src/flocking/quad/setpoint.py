"""What a GUIDED-mode vehicle takes: position, velocity, acceleration targets and yaw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _as_rows(x, n: int | None, name: str, width: int) -> np.ndarray | None:
    if x is None:
        return None
    a = np.array(x, dtype=float)
    if width == 1:
        a = np.broadcast_to(a, (n,) if n is not None else a.shape).copy() if a.ndim == 0 else a
        if a.ndim != 1:
            raise ValueError(f"{name} must have shape (n,)")
    elif a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width})")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} rows, expected {n}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Setpoint:
    """Targets for n vehicles, world ENU; like SET_POSITION_TARGET_LOCAL_NED with a type_mask.

    Any field may be ``None`` (ignored for every vehicle) and any entry NaN (ignored for that
    vehicle and axis), as MAVLink's type_mask ignores fields.

    Attributes
    ----------
    position : (n, 3) ndarray or None, [m]
    velocity : (n, 3) ndarray or None, [m/s]
        Feed-forward added to the position loop's output; the target itself where the position
        is ignored.
    acceleration : (n, 3) ndarray or None, [m/s^2]
        Feed-forward added to the velocity loop's output.
    yaw : (n,) ndarray or None, [rad]
        Heading of the body x axis, ENU (0 = east, counter-clockwise). Ignored: hold the heading
        the vehicle has when the position loop runs.

    An axis with neither position nor velocity is not velocity-controlled: its acceleration
    comes from the feed-forward alone (zero when absent), and its integrator is frozen.
    """

    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    yaw: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = None
        for name in ("position", "velocity", "acceleration"):
            a = _as_rows(getattr(self, name), n, name, 3)
            if a is not None:
                n = a.shape[0]
            object.__setattr__(self, name, a)
        object.__setattr__(self, "yaw", _as_rows(self.yaw, n, "yaw", 1))

    def expand(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(position, velocity, acceleration, yaw)`` as (n, 3), (n, 3), (n, 3), (n,) with NaN
        where absent."""
        out = []
        for name in ("position", "velocity", "acceleration"):
            a = getattr(self, name)
            if a is None:
                a = np.full((n, 3), np.nan)
            elif a.shape[0] != n:
                raise ValueError(f"setpoint {name} has {a.shape[0]} rows for {n} vehicles")
            out.append(a)
        yaw = self.yaw
        if yaw is None:
            yaw = np.full(n, np.nan)
        elif yaw.shape[0] != n:
            raise ValueError(f"setpoint yaw has {yaw.shape[0]} rows for {n} vehicles")
        out.append(yaw)
        return tuple(out)


__all__ = ["Setpoint"]
