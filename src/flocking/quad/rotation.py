"""Unit quaternions, batched: Hamilton product, scalar first ``(w, x, y, z)``.

A quaternion ``att`` maps body (FLU) vectors to world (ENU) vectors:
``v_world = att (x) (0, v_body) (x) conj(att)``, i.e. ``v_world = R(att) v_body`` with the
rotation matrix of :func:`to_matrix`. (MAVLink's ATTITUDE_QUATERNION has the same order but
FRD/NED frames; scipy's ``Rotation.from_quat`` takes scalar last.)
"""

from __future__ import annotations

import numpy as np


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b``.

    Parameters
    ----------
    a, b : (..., 4) ndarray
        Quaternions ``(w, x, y, z)``.

    Returns
    -------
    (..., 4) ndarray
    """
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``u x v`` over the last axis (..., 3), broadcasting; cheaper than ``np.cross``."""
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx], axis=-1)


def conjugate(a: np.ndarray) -> np.ndarray:
    """``(w, -x, -y, -z)``, the inverse of a unit quaternion; (..., 4)."""
    return a * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(a: np.ndarray) -> np.ndarray:
    """``a / |a|``; (..., 4)."""
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def to_matrix(a: np.ndarray) -> np.ndarray:
    """Rotation matrices ``R`` (body -> world) of unit quaternions.

    Parameters
    ----------
    a : (..., 4) ndarray

    Returns
    -------
    (..., 3, 3) ndarray
        ``R = [[1-2(y^2+z^2), 2(xy-wz), 2(xz+wy)], [2(xy+wz), 1-2(x^2+z^2), 2(yz-wx)],
        [2(xz-wy), 2(yz+wx), 1-2(x^2+y^2)]]``.
    """
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    r = np.empty(a.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[..., 0, 1] = 2.0 * (x * y - w * z)
    r[..., 0, 2] = 2.0 * (x * z + w * y)
    r[..., 1, 0] = 2.0 * (x * y + w * z)
    r[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[..., 1, 2] = 2.0 * (y * z - w * x)
    r[..., 2, 0] = 2.0 * (x * z - w * y)
    r[..., 2, 1] = 2.0 * (y * z + w * x)
    r[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


def from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices; (..., 3, 3) -> (..., 4).

    Shepperd's method: of ``4w^2 = 1 + tr R`` and ``4x_i^2 = 1 + 2R_ii - tr R`` the largest is
    taken as the pivot, for accuracy at every angle.
    """
    r = np.asarray(r, dtype=float)
    tr = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    cand = np.stack(
        [
            1.0 + tr,
            1.0 + 2 * r[..., 0, 0] - tr,
            1.0 + 2 * r[..., 1, 1] - tr,
            1.0 + 2 * r[..., 2, 2] - tr,
        ],
        axis=-1,
    )
    k = np.argmax(cand, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 0.0))
    wx = r[..., 2, 1] - r[..., 1, 2]  # 4 w x
    wy = r[..., 0, 2] - r[..., 2, 0]  # 4 w y
    wz = r[..., 1, 0] - r[..., 0, 1]  # 4 w z
    xy = r[..., 0, 1] + r[..., 1, 0]  # 4 x y
    xz = r[..., 0, 2] + r[..., 2, 0]  # 4 x z
    yz = r[..., 1, 2] + r[..., 2, 1]  # 4 y z
    quarter = s / 4
    allq = np.stack(  # (..., pivot, component): the quaternion computed from each pivot
        [
            np.stack([quarter, wx / s, wy / s, wz / s], axis=-1),
            np.stack([wx / s, quarter, xy / s, xz / s], axis=-1),
            np.stack([wy / s, xy / s, quarter, yz / s], axis=-1),
            np.stack([wz / s, xz / s, yz / s, quarter], axis=-1),
        ],
        axis=-2,
    )
    q = np.take_along_axis(allq, k[..., None, None], axis=-2)[..., 0, :]
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    return normalize(q)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``(cos(a/2), sin(a/2) u)`` for unit axes ``u`` (..., 3) and angles (...) [rad]."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    u = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    h = 0.5 * angle[..., None]
    return np.concatenate([np.cos(h), np.sin(h) * u], axis=-1)


def from_rotvec(r: np.ndarray) -> np.ndarray:
    """``exp``: the rotations by ``|r|`` [rad] about ``r / |r|``, rotation vectors (..., 3) ->
    (..., 4); below 1e-12 rad the first-order ``(1, r / 2)``, normalised."""
    r = np.asarray(r, dtype=float)
    a = np.linalg.norm(r, axis=-1)
    small = a < 1e-12
    out = from_axis_angle(np.where(small[..., None], 1.0, r), np.where(small, 0.0, a))
    tiny = normalize(np.concatenate([np.ones_like(a)[..., None], 0.5 * r], axis=-1))
    return np.where(small[..., None], tiny, out)


def to_rotvec(a: np.ndarray) -> np.ndarray:
    """``log``: the rotation vectors (..., 3) [rad] of unit quaternions (..., 4), the shorter
    way round (angles in [0, pi])."""
    a = np.asarray(a, dtype=float)
    a = np.where(a[..., :1] >= 0, a, -a)
    s = np.linalg.norm(a[..., 1:], axis=-1)
    small = s < 1e-12
    scale = np.where(small, 2.0, 2.0 * np.arctan2(s, a[..., 0]) / np.where(small, 1.0, s))
    return scale[..., None] * a[..., 1:]


def from_yaw(yaw: np.ndarray) -> np.ndarray:
    """Rotations about world ``z`` by ``yaw`` (n,) [rad] (ENU: 0 = facing east); (n, 4)."""
    yaw = np.asarray(yaw, dtype=float)
    z = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), z, z, np.sin(yaw / 2)], axis=-1)


def yaw_of(a: np.ndarray) -> np.ndarray:
    """Heading of the body x axis in the world, ``atan2(R_10, R_00)`` [rad]; (..., 4) -> (...)."""
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    return np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def body_z(a: np.ndarray) -> np.ndarray:
    """Third column of ``R(a)``: the thrust axis in the world frame; (..., 4) -> (..., 3)."""
    w, x, y, z = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    return np.stack(
        [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)], axis=-1
    )


def between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Shortest-arc rotation taking unit vectors ``u`` to ``v`` (..., 3) -> (..., 4).

    ``q = normalize((1 + u.v, u x v))``; for (nearly) opposite vectors the half-turn about an
    axis perpendicular to ``u``.
    """
    c = cross(u, v)
    d = np.sum(u * v, axis=-1)
    q = np.concatenate([(1.0 + d)[..., None], c], axis=-1)
    opposite = 1.0 + d < 1e-12
    if np.any(opposite):
        perp = cross(u, np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(perp, axis=-1) < 1e-6
        perp = np.where(small[..., None], cross(u, np.array([0.0, 1.0, 0.0])), perp)
        half = np.concatenate([np.zeros(d.shape + (1,)), perp], axis=-1)
        q = np.where(opposite[..., None], half, q)
    return normalize(q)


__all__ = [
    "between",
    "body_z",
    "conjugate",
    "cross",
    "from_axis_angle",
    "from_matrix",
    "from_yaw",
    "multiply",
    "normalize",
    "to_matrix",
    "yaw_of",
]
