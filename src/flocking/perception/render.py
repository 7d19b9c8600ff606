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
        depth, ids, d = self.geometry_many(np.asarray(pos, float)[None], np.asarray(att)[None])
        return depth[0], ids[0], d[0]

    def geometry_many(self, pos: np.ndarray, att: np.ndarray):
        """:meth:`geometry` for ``n`` cameras at once.

        Parameters
        ----------
        pos : (n, 3) ndarray, [m]
        att : (n, 4) ndarray

        Returns
        -------
        depth : (n, HW) ndarray, [m]
        ids : (n, HW) int ndarray
        d : (n, HW, 3) ndarray
            World ray directions with ``z_c = 1``.
        """
        sc = self.scene
        p = np.asarray(pos, dtype=float)
        n = p.shape[0]
        d = np.einsum("hk,njk->nhj", self.rays_c, camera_to_world(att))  # (n, HW, 3) world
        hw = d.shape[1]
        depth = np.full((n, hw), np.inf)
        ids = np.zeros((n, hw), dtype=np.int32)
        if sc.n_planes:
            den = d @ sc.plane_normals.T  # (n, HW, P)
            num = np.einsum("pk,npk->np", sc.plane_normals, sc.plane_points[None] - p[:, None])
            with np.errstate(divide="ignore", invalid="ignore"):
                z = num[:, None, :] / den
            z[~(z > 0)] = np.inf
            k = np.argmin(z, axis=2)
            depth = np.take_along_axis(z, k[..., None], axis=2)[..., 0]
            ids = np.where(np.isfinite(depth), k + 1, 0).astype(np.int32)
        if sc.n_spheres:
            dd = np.einsum("nik,nik->ni", d, d)  # (n, HW)
            oc = sc.centers[None] - p[:, None]  # (n, M, 3)
            b = np.einsum("nik,nmk->nim", d, oc)  # (n, HW, M)
            cc = np.einsum("nmk,nmk->nm", oc, oc) - sc.radii**2  # (n, M)
            disc = b * b - dd[..., None] * cc[:, None, :]
            with np.errstate(invalid="ignore"):
                z = (b - np.sqrt(disc)) / dd[..., None]
            z[~((disc >= 0) & (z > 0))] = np.inf
            k = np.argmin(z, axis=2)
            zk = np.take_along_axis(z, k[..., None], axis=2)[..., 0]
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
        pos = np.asarray(pos, dtype=float)
        return self.render_many(t, pos[None], np.asarray(att, dtype=float)[None], rng)[0]

    def render_many(
        self, t: float, pos: np.ndarray, att: np.ndarray, rng: np.random.Generator | None
    ) -> list[Frame]:
        """The frames of ``n`` cameras at ``pos`` (n, 3) [m], ``att`` (n, 4) at time ``t`` [s],
        all pixels of all cameras at once (one noise draw of shape (n, H, W)).

        Parameters
        ----------
        rng : numpy.random.Generator or None
            Source of the gray noise; None renders without noise.
        """
        sc = self.scene
        spec = self.spec
        p = np.asarray(pos, dtype=float)
        att = np.asarray(att, dtype=float)
        n = p.shape[0]
        depth, ids, d = self.geometry_many(p, att)
        origin = np.broadcast_to(p[:, None, :], d.shape)
        gray = np.zeros(depth.shape)
        hit = np.isfinite(depth)
        on_plane = hit & (ids <= sc.n_planes)
        on_sphere = ids > sc.n_planes
        if on_plane.any():
            k = ids[on_plane] - 1
            pts = origin[on_plane] + depth[on_plane, None] * d[on_plane]
            uv = np.einsum("ijk,ik->ij", self.basis[k], pts)  # the plane's own 2D coordinates
            gray[on_plane] = albedo(uv, ids[on_plane]) * lambert(sc.plane_normals[k])
        if on_sphere.any():
            k = ids[on_sphere] - sc.n_planes - 1
            rel = origin[on_sphere] + depth[on_sphere, None] * d[on_sphere] - sc.centers[k]
            gray[on_sphere] = albedo(rel, ids[on_sphere]) * lambert(rel / sc.radii[k, None])
        gray *= 255.0
        if rng is not None and spec.noise_sigma > 0:
            gray += rng.normal(0.0, spec.noise_sigma, gray.shape)
        image = np.clip(np.rint(gray), 0, 255).astype(np.uint8)
        shape = (n, spec.height, spec.width)
        image, depth, ids = image.reshape(shape), depth.reshape(shape), ids.reshape(shape)
        return [
            Frame(float(t), image[i], depth[i], ids[i], p[i].copy(), att[i].copy())
            for i in range(n)
        ]


__all__ = ["Frame", "Renderer"]
