"""What the camera can see: the room's planes and the obstacle spheres, with their textures.

Object ids (the renderer's id map): 0 nothing, ``1 .. P`` the planes in order, ``P + 1 .. P + M``
the spheres in order (:meth:`Scene.plane_id`, :meth:`Scene.sphere_id`).

Textures are albedos in [0, 1] fixed in each object's own coordinates (a plane's 2D
coordinates along two in-plane axes, :func:`plane_basis`; a sphere's points relative to its
centre), so a surface point keeps its gray level wherever the camera is (brightness
constancy). The albedo is two octaves of value noise: pseudo-random values on an integer
lattice of cell ``s`` [m], interpolated with smoothstep weights,

    a(X) = a0 + a1 clip(0.5 + k (0.6 n(X / s1) + 0.4 n(X / s2) - 0.5), 0, 1),

with a lattice hash seeded by the object id, so each object has its own pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Light: a directional source from above (world ENU, unit), and the ambient share.
LIGHT_DIR = np.array([0.5, 0.3, 0.8]) / np.linalg.norm([0.5, 0.3, 0.8])
AMBIENT = 0.5
#: Texture: lattice cells [m] of the two octaves, and the albedo's offset and span.
CELLS = (0.1, 0.4)
ALBEDO0, ALBEDO_SPAN = 0.1, 0.85
#: Gain of the noise about its mean 0.5 (then clipped to [0, 1]): the sum of two interpolated
#: octaves has a standard deviation of only about 0.13.
CONTRAST = 2.5


@dataclass(frozen=True)
class Scene:
    """Planes (the room) and spheres (the obstacles), world ENU.

    Attributes
    ----------
    plane_points : (P, 3) ndarray, [m]
    plane_normals : (P, 3) ndarray
        Unit normals pointing into the room (the free side).
    centers : (M, 3) ndarray, [m]
    radii : (M,) ndarray, [m]
    """

    plane_points: np.ndarray
    plane_normals: np.ndarray
    centers: np.ndarray
    radii: np.ndarray

    @classmethod
    def room(
        cls,
        lo=(0.0, 0.0, 0.0),
        hi=(10.0, 8.0, 3.0),
        spheres: list[tuple[tuple[float, float, float], float]] | None = None,
    ) -> Scene:
        """A box room ``lo``-``hi`` [m] (floor, ceiling, walls x-, x+, y-, y+) and spheres.

        The default box is the paper-room layout of :mod:`flocking.localization`.
        """
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        eye = np.eye(3)
        points = np.array([lo, hi, lo, hi, lo, hi])
        normals = np.array([eye[2], -eye[2], eye[0], -eye[0], eye[1], -eye[1]])
        spheres = spheres or []
        centers = np.array([c for c, _ in spheres], dtype=float).reshape(-1, 3)
        radii = np.array([r for _, r in spheres], dtype=float).reshape(-1)
        return cls(points, normals, centers, radii)

    @property
    def n_planes(self) -> int:
        """Number of planes (the room's floor, ceiling and walls)."""
        return self.plane_normals.shape[0]

    @property
    def n_spheres(self) -> int:
        """Number of obstacle spheres."""
        return self.radii.shape[0]

    def plane_id(self, k: int) -> int:
        """Object id of plane ``k`` in the id map (0 is nothing hit)."""
        return 1 + k

    def sphere_id(self, k: int) -> int:
        """Object id of sphere ``k`` in the id map."""
        return 1 + self.n_planes + k

    def planes_only(self) -> Scene:
        """The same room without its spheres (what the detector knows)."""
        return Scene(self.plane_points, self.plane_normals, np.zeros((0, 3)), np.zeros(0))


_PRIMES = (np.uint32(0x8DA6B343), np.uint32(0xD8163841), np.uint32(0xCB1AB31F))


def _mix(h: np.ndarray) -> np.ndarray:
    """A value in [0, 1) from a uint32 key (the xorshift-multiply finaliser of a hash)."""
    h = h ^ (h >> np.uint32(15))
    h *= np.uint32(0x2C1B3C6D)
    h ^= h >> np.uint32(12)
    h *= np.uint32(0x297A2D39)
    h ^= h >> np.uint32(15)
    return h.astype(np.float32) * np.float32(1.0 / 4294967296.0)


def value_noise(x: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Lattice noise in [0, 1), interpolated (smoothstep weights, C1 across cells).

    Parameters
    ----------
    x : (k, dim) ndarray
        Points in lattice units, dim 2 or 3 (bi- or trilinear interpolation).
    seed : (k,) int ndarray
    """
    base = np.floor(x)
    frac = (x - base).astype(np.float32)
    w = frac * frac * (np.float32(3.0) - np.float32(2.0) * frac)
    i = base.astype(np.int64).astype(np.uint32)
    key0 = seed.astype(np.uint32) * np.uint32(0x165667B1)
    dim = x.shape[1]
    # per-axis keys of the two lattice neighbours, combined by xor: h = mix(k_x ^ k_y ^ k_z ^ s)
    keys = [(i[:, a] * _PRIMES[a], (i[:, a] + np.uint32(1)) * _PRIMES[a]) for a in range(dim)]
    out = np.zeros(len(x), dtype=np.float32)
    for corner in range(1 << dim):
        h = key0.copy()
        wt = np.ones(len(x), dtype=np.float32)
        for a in range(dim):
            bit = (corner >> a) & 1
            h ^= keys[a][bit]
            wt *= w[:, a] if bit else np.float32(1.0) - w[:, a]
        out += wt * _mix(h)
    return out


def albedo(points: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Albedo in [0, 1] of surface points in their objects' own coordinates.

    Parameters
    ----------
    points : (k, dim) ndarray, [m]
        Plane points in the plane's 2D coordinates, or sphere points relative to the centre.
    ids : (k,) int ndarray
        Object ids (seed of each object's pattern).
    """
    n1 = value_noise(points / CELLS[0], ids)
    n2 = value_noise(points / CELLS[1], ids + 7919)
    mix = np.clip(0.5 + CONTRAST * (0.6 * n1 + 0.4 * n2 - 0.5), 0.0, 1.0)
    return ALBEDO0 + ALBEDO_SPAN * mix


def plane_basis(normals: np.ndarray) -> np.ndarray:
    """Two unit in-plane axes per plane, (P, 2, 3): a plane's texture coordinates are
    ``(e1 . X, e2 . X)`` of its world points ``X``."""
    n = np.asarray(normals, dtype=float)
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    return np.stack([e1, e2], axis=1)


def lambert(normals: np.ndarray) -> np.ndarray:
    """Shading ``AMBIENT + (1 - AMBIENT) max(0, n . l)`` of unit normals (k, 3)."""
    return AMBIENT + (1.0 - AMBIENT) * np.maximum(normals @ LIGHT_DIR, 0.0)


__all__ = ["AMBIENT", "LIGHT_DIR", "Scene", "albedo", "lambert", "plane_basis", "value_noise"]
