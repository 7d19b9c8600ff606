"""A numpy ray caster: the camera's gray image with its depth and object-id maps.

Every pixel's ray ``X(Z) = p + Z d``, ``d = R(att) C v_c`` with ``v_c`` scaled to ``z_c = 1``
(:mod:`flocking.perception.camera`), so the ray parameter is the optical depth ``Z`` [m]:

- plane ``n . (X - y) = 0``: ``Z = n . (y - p) / (n . d)``, kept where ``Z > 0``;
- sphere ``|X - c| = R``: ``Z = (b - sqrt(b^2 - |d|^2 (|p - c|^2 - R^2))) / |d|^2``,
  ``b = d . (c - p)``, the nearer root, kept where real and ``> 0``.

The nearest hit wins. Gray level ``g = 255 a(X) s(n)`` (albedo of :func:`scene.albedo` times
the Lambert shading of :func:`scene.lambert`) plus ``N(0, sigma^2)`` noise, rounded and clipped
to uint8. All pixels are done at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.perception.camera import CameraSpec, camera_to_world
from flocking.perception.scene import Scene, albedo, lambert, plane_basis


@dataclass(frozen=True)
class Frame:
    """One camera frame and its ground truth.

    Attributes
    ----------
    t : float, [s]
    image : (H, W) uint8 ndarray
    depth : (H, W) float ndarray, [m]
        Optical depth ``z_c`` of the surface seen; ``inf`` where no object is hit.
    ids : (H, W) int ndarray
        Object id seen (:class:`~flocking.perception.scene.Scene`); 0 where nothing.
    pos : (3,) ndarray, [m]
    att : (4,) ndarray
        The camera's pose at ``t`` (the vehicle's true position and attitude).
    """

    t: float
    image: np.ndarray
    depth: np.ndarray
    ids: np.ndarray
    pos: np.ndarray
    att: np.ndarray


class Renderer:
    """Renders a :class:`Scene` through a :class:`CameraSpec` (the rays are computed once).

    Parameters
    ----------
    spec : CameraSpec
    scene : Scene
    """

    def __init__(self, spec: CameraSpec, scene: Scene) -> None:
        self.spec = spec
        self.scene = scene
        self.rays_c = spec.pixel_rays().reshape(-1, 3)  # (HW, 3), z_c = 1
        self.basis = plane_basis(scene.plane_normals) if scene.n_planes else np.zeros((0, 2, 3))

    def geometry(self, pos: np.ndarray, att: np.ndarray):
        """Optical depth, object id and world ray of every pixel, without shading.

        Returns
        -------
        depth : (HW,) ndarray, [m]
        ids : (HW,) int ndarray
        d : (HW, 3) ndarray
            World ray directions with ``z_c = 1``.
        """
        sc = self.scene
        p = np.asarray(pos, dtype=float)
        d = self.rays_c @ camera_to_world(att).T  # (HW, 3) world
        hw = d.shape[0]
        depth = np.full(hw, np.inf)
        ids = np.zeros(hw, dtype=np.int32)
        if sc.n_planes:
            den = d @ sc.plane_normals.T  # (HW, P)
            num = np.einsum("pk,pk->p", sc.plane_normals, sc.plane_points - p)  # (P,)
            with np.errstate(divide="ignore", invalid="ignore"):
                z = num[None, :] / den
            z[~(z > 0)] = np.inf
            k = np.argmin(z, axis=1)
            depth = np.take_along_axis(z, k[:, None], axis=1)[:, 0]
            ids = np.where(np.isfinite(depth), k + 1, 0).astype(np.int32)
        if sc.n_spheres:
            dd = np.einsum("ik,ik->i", d, d)  # (HW,)
            oc = sc.centers - p  # (M, 3)
            b = d @ oc.T  # (HW, M)
            cc = np.einsum("mk,mk->m", oc, oc) - sc.radii**2  # (M,)
            disc = b * b - dd[:, None] * cc[None, :]
            with np.errstate(invalid="ignore"):
                z = (b - np.sqrt(disc)) / dd[:, None]
            z[~((disc >= 0) & (z > 0))] = np.inf
            k = np.argmin(z, axis=1)
            zk = np.take_along_axis(z, k[:, None], axis=1)[:, 0]
            hit = zk < depth
            depth = np.where(hit, zk, depth)
            ids = np.where(hit, sc.n_planes + 1 + k, ids)
        return depth, ids, d

    def render(
        self, t: float, pos: np.ndarray, att: np.ndarray, rng: np.random.Generator | None
    ) -> Frame:
        """The frame seen from ``pos`` (3,) [m] with attitude ``att`` (4,) at time ``t`` [s].

        Parameters
        ----------
        rng : numpy.random.Generator or None
            Source of the gray noise; None renders without noise.
        """
        sc = self.scene
        spec = self.spec
        p = np.asarray(pos, dtype=float)
        depth, ids, d = self.geometry(p, att)
        gray = np.zeros(depth.shape)
        hit = np.isfinite(depth)
        on_plane = hit & (ids <= sc.n_planes)
        on_sphere = ids > sc.n_planes
        if on_plane.any():
            k = ids[on_plane] - 1
            pts = p + depth[on_plane, None] * d[on_plane]
            uv = np.einsum("ijk,ik->ij", self.basis[k], pts)  # the plane's own 2D coordinates
            gray[on_plane] = albedo(uv, ids[on_plane]) * lambert(sc.plane_normals[k])
        if on_sphere.any():
            k = ids[on_sphere] - sc.n_planes - 1
            rel = p + depth[on_sphere, None] * d[on_sphere] - sc.centers[k]
            gray[on_sphere] = albedo(rel, ids[on_sphere]) * lambert(rel / sc.radii[k, None])
        gray *= 255.0
        if rng is not None and spec.noise_sigma > 0:
            gray += rng.normal(0.0, spec.noise_sigma, gray.shape)
        image = np.clip(np.rint(gray), 0, 255).astype(np.uint8)
        shape = (spec.height, spec.width)
        return Frame(
            float(t),
            image.reshape(shape),
            depth.reshape(shape),
            ids.reshape(shape),
            p.copy(),
            np.asarray(att, dtype=float).copy(),
        )


__all__ = ["Frame", "Renderer"]
