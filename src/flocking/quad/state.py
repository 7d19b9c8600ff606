"""The batched state of n quadrotors (a frozen dataclass) and how to build one."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from flocking.quad import rotation
from flocking.quad.params import QuadParams


def _readonly(x, shape_tail: tuple[int, ...], name: str, n: int | None) -> np.ndarray:
    a = np.array(x, dtype=float)  # a copy: the state never aliases the caller's arrays
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, shape_tail))})")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} rows, expected {n}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class QuadState:
    """State of n quadrotors at time ``t``.

    Attributes
    ----------
    t : float, [s]
    q : (n, 3) ndarray, [m]
        Positions of the centres of mass, world ENU.
    p : (n, 3) ndarray, [m/s]
        Velocities, world ENU.
    att : (n, 4) ndarray
        Attitude quaternions, scalar first ``(w, x, y, z)``, body FLU -> world ENU
        (:mod:`flocking.quad.rotation`).
    omega : (n, 3) ndarray, [rad/s]
        Body rates, body frame.
    rotor : (n, 4) ndarray, [rad/s]
        Rotor speeds, PX4 quad-x order (:mod:`flocking.quad.params`).
    """

    t: float
    q: np.ndarray
    p: np.ndarray
    att: np.ndarray
    omega: np.ndarray
    rotor: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(self.t))
        q = _readonly(self.q, (3,), "q", None)
        n = q.shape[0]
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "p", _readonly(self.p, (3,), "p", n))
        object.__setattr__(self, "att", _readonly(self.att, (4,), "att", n))
        object.__setattr__(self, "omega", _readonly(self.omega, (3,), "omega", n))
        object.__setattr__(self, "rotor", _readonly(self.rotor, (4,), "rotor", n))

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return self.q.shape[0]

    @property
    def yaw(self) -> np.ndarray:
        """(n,) heading of the body x axis [rad], ENU (0 = east, counter-clockwise)."""
        return rotation.yaw_of(self.att)

    def replace(self, **changes) -> QuadState:
        """A copy with some fields changed."""
        return replace(self, **changes)


def hover_state(
    params: QuadParams,
    positions: np.ndarray,
    yaw: np.ndarray | float = 0.0,
    t: float = 0.0,
) -> QuadState:
    """The state of n vehicles at rest, level, rotors at hover speed.

    Parameters
    ----------
    params : QuadParams
    positions : (n, 3) array_like, [m]
    yaw : float or (n,) array_like, [rad]
    t : float, [s]

    Returns
    -------
    QuadState
        Zero velocities and body rates, the attitudes of ``yaw`` about the world z axis.
    """
    q = np.asarray(positions, dtype=float).reshape(-1, 3)
    n = q.shape[0]
    yaw = np.broadcast_to(np.asarray(yaw, dtype=float), (n,))
    return QuadState(
        t=t,
        q=q,
        p=np.zeros((n, 3)),
        att=rotation.from_yaw(yaw),
        omega=np.zeros((n, 3)),
        rotor=np.full((n, 4), params.hover_rotor_speed),
    )


__all__ = ["QuadState", "hover_state"]
