"""Spheres from one camera: the flow the known room does not explain, sized by its silhouette.

Inputs per frame: the gray image, the vehicle's attitude, velocity and position estimate (the
position only to place the known room planes, as the guidance does; the spheres are unknown).
Per frame, against an earlier frame (:mod:`flocking.perception.flow`): the newest one at least
``shift`` back along the path, at most ``baseline`` frames back, where the shift is
``min(shift, near_share * s_near)`` (at least ``min_shift``) when the previous measured frame
saw a sphere whose surface was ``s_near`` away (see :class:`DetectorParams`):

1. the earlier image is de-rotated with the two attitudes (the infinite homography), and dense
   Farneback flow is computed to the current image; the camera's displacement is
   ``T = R_c^T v (t_k - t_j)`` (mean velocity of the frames between);
2. each pixel's inverse depth ``rho_hat = a . flow / |a|^2``; the room's inverse depth
   ``rho_plane`` is ray-cast from the known planes; an *obstacle pixel* is one whose flow
   residual along ``a`` exceeds ``min_residual`` px, ``a . (flow - a rho_plane) / |a| >
   min_residual``, whose depth is at most ``closer`` of the room's (``rho_hat > rho_plane /
   closer``), and whose local entropy (:mod:`flocking.perception.entropy`) is at least
   ``min_entropy`` bits: the paper's second cue, used here as the test that a window has the
   texture flow needs;
3. obstacle pixels are cleaned (morphological opening, then closing) and grouped into connected
   blobs of at least ``min_pixels``; each blob's silhouette is its smallest enclosing circle,
   centre pixel ``c`` and radius ``r_px``: the sphere's direction ``u`` is the ray of ``c``,
   its angular radius ``alpha`` the mean angle between ``u`` and rays of the circle;
4. range to the centre ``D``: a sphere of radius ``R = D sin(alpha)`` seen along ``u`` puts the
   surface at range ``s = D h(theta)``, ``h = cos(theta) - sqrt(sin^2(alpha) - sin^2(theta))``,
   along a ray at angle ``theta`` from ``u``; its optical depth is ``s / |v|`` (``v`` the
   pixel ray with ``z_c = 1``), so the flow of the disc's pixels is ``(1 / D) b`` with
   ``b = a |v| / h``; each pixel within ``inner * alpha`` of ``u`` (away from the boundary,
   where the dense flow is blurred into the farther background's) gives
   ``1 / D_i = b_i . flow_i / |b_i|^2``, and ``1 / D`` is their ``|b_i|^2``-weighted median.
   Then ``R = D sin(alpha)``, the centre is ``p + D R_c u``. Discarded: ``D > max_range``,
   ``R < min_radius``, and a sphere whose centre is nearer than ``free_share * R`` to a known
   plane or behind it (mostly inside the room's surfaces: a blob on a known plane);
5. time to contact: ``tau = (D - R) / (v . u_world)`` (inf when not closing), and, as the
   paper's flow cue, the divergence of an affine fit ``flow = A x + b`` over the disc:
   ``tau_div = 2 dt / tr(A)`` (exact for a fronto-parallel surface approached head-on).

Uncertainties: ``sigma(1/D) = 1.2533 x 1.4826 MAD / sqrt(k / w^2)``, the median's standard
error over the ``k`` pixels counted as ``k / w^2`` independent samples (Farneback's window
``w x w`` correlates the flow errors within it), ``sigma(alpha)`` one pixel of the
silhouette, propagated to the centre (along the ray ``sigma_D``, across it
``D sigma(alpha)``) and radius.

Where the paper is silent: it names "optical flow and image entropy" only. The de-rotation, the
subtraction of the room's flow, the silhouette sphere model, the thresholds and the use of
entropy as the texture test are this project's choices (docs/perception.md).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from flocking.perception.camera import CameraSpec, camera_to_world
from flocking.perception.entropy import local_entropy
from flocking.perception.flow import (
    FlowParams,
    inverse_depth,
    parallax_basis,
    translational_flow,
)
from flocking.perception.render import Renderer
from flocking.perception.scene import Scene


@dataclass(frozen=True)
class DetectorParams:
    """Thresholds of :class:`SphereDetector` (see the module docstring).

    Attributes
    ----------
    baseline : int, [frames]
        Most frames between the two images compared.
    shift : float, [m]
        The earlier image is the newest one at least this far back along the path (velocity
        times time), or the oldest kept: parallax grows with the shift, flow error does not.
    near_share, min_shift : float, [m]
        Close up the shift shrinks to ``near_share`` times the nearest surface range the
        previous measured frame estimated, but not below ``min_shift`` **(choice)**: the flow
        of a point at pixel offset ``x`` and optical depth ``Z`` is about ``x T_z / Z``, and
        Farneback (3 levels, 7 px window) measured the flow of a sphere's near side up to
        about 10 px at 160 x 120 and far too little beyond (at 1.2 m with the 0.3 m shift the
        outer half of a sphere beside the path moves 12-20 px and dropped out of the mask, so
        the silhouette lost that half and the centre estimate drifted towards the image
        centre by up to 0.4 m, issue 19); ``T_z <= 0.1 Z`` keeps it near 8 px at the image's
        edge (80 px from the centre).
    min_residual : float, [px]
    smooth : int, [px]
        Side of the window over which the residual and inverse depth are averaged.
    closer : float
        An obstacle pixel's depth is at most this share of the room's.
    min_entropy : float, [bit]
    entropy_window, entropy_bins : int
    min_pixels : int
        Smallest blob (the issue's "in view": at least 30 pixels).
    max_range : float, [m]
        Farther estimates are discarded (too little parallax to trust).
    min_radius : float, [m]
        Smaller spheres are discarded (specks of flow noise on the room's surfaces).
    inner : float
        The range is fitted over the pixels within ``inner * alpha`` of the silhouette's
        centre (away from the boundary, where the flow is blurred into the background's).
    free_share : float
        A sphere whose centre is nearer than ``free_share * R`` to a known plane, or behind
        it, is discarded: it lies mostly inside the room's surfaces (a blob on a known plane).
    """

    baseline: int = 15
    shift: float = 0.3
    min_residual: float = 0.5
    closer: float = 0.7
    smooth: int = 5
    min_entropy: float = 2.0
    entropy_window: int = 9
    entropy_bins: int = 16
    min_pixels: int = 30
    max_range: float = 6.0
    min_radius: float = 0.25
    inner: float = 0.7
    free_share: float = 0.5
    near_share: float = 0.1
    min_shift: float = 0.1
    flow: FlowParams = field(default_factory=FlowParams)


@dataclass(frozen=True)
class SphereEstimate:
    """One sphere seen in one frame (world ENU).

    Attributes
    ----------
    center : (3,) ndarray, [m]
    radius : float, [m]
    sigma_center : float, [m]
        Standard deviation of the centre, the larger of along and across the ray.
    sigma_radius : float, [m]
    ttc : float, [s]
        Time to contact of the surface along the line of sight, ``(D - R) / (v . u)``.
    ttc_div : float, [s]
        Time to contact from the flow divergence.
    pixel : (2,) ndarray, [px]
        Silhouette centre; ``radius_px`` its radius [px]; ``pixels`` the blob's size.
    entropy : float, [bit]
        Mean local entropy over the blob.
    """

    center: np.ndarray
    radius: float
    sigma_center: float
    sigma_radius: float
    ttc: float
    ttc_div: float
    pixel: np.ndarray
    radius_px: float
    pixels: int
    entropy: float


@dataclass(frozen=True)
class _Past:
    t: float
    image: np.ndarray
    pos: np.ndarray
    att: np.ndarray
    vel: np.ndarray


class SphereDetector:
    """Per-frame sphere estimates from a camera's images (module docstring).

    Parameters
    ----------
    spec : CameraSpec
    room : Scene
        The known planes (its spheres, if any, are ignored).
    params : DetectorParams
    """

    def __init__(self, spec: CameraSpec, room: Scene, params: DetectorParams | None = None) -> None:
        self.spec = spec
        self.params = params or DetectorParams()
        self.room = Renderer(spec, room.planes_only())
        self.rays = spec.pixel_rays()  # (H, W, 3), z_c = 1
        self.ray_norm = np.linalg.norm(self.rays, axis=-1)
        self.past: deque[_Past] = deque(maxlen=self.params.baseline + 1)
        self.last_mask: np.ndarray | None = None
        #: whether the last :meth:`update` measured (had an earlier frame with parallax
        #: enough): when not, an empty answer is no evidence that nothing is there
        self.measured = False
        #: [m] the nearest surface range estimated in the last measured frame (None: no
        #: sphere); it shortens the next frame's shift (:class:`DetectorParams`)
        self.near: float | None = None
        #: [m] the path travelled between the two frames the last measured frame compared
        self.last_shift: float | None = None

    def reset(self) -> None:
        """Forget every past frame (a new flight, or a gap in the video)."""
        self.past.clear()
        self.measured = False
        self.near = None

    def update(
        self, t: float, image: np.ndarray, pos: np.ndarray, att: np.ndarray, vel: np.ndarray
    ) -> list[SphereEstimate]:
        """Add a frame and return the spheres seen in it (none until ``baseline`` frames;
        :attr:`measured` says whether it could have seen any).

        Parameters
        ----------
        t : float, [s]
        image : (H, W) uint8 ndarray
        pos : (3,) ndarray, [m]
            Position estimate (places the known planes).
        att : (4,) ndarray
        vel : (3,) ndarray, [m/s]
            World velocity.
        """
        now = _Past(float(t), image, np.asarray(pos, float), np.asarray(att, float),
                    np.asarray(vel, float))  # fmt: skip
        self.past.append(now)
        self.measured = False
        if len(self.past) < 3:
            return []
        span = list(self.past)
        prm = self.params
        shift = prm.shift
        if self.near is not None:  # close up: keep the near sphere's flow within Farneback's
            shift = max(prm.min_shift, min(shift, prm.near_share * self.near))
        travelled = 0.0
        j = 0
        for j in range(len(span) - 2, -1, -1):
            travelled += float(np.linalg.norm(span[j + 1].vel)) * (span[j + 1].t - span[j].t)
            if travelled >= shift:
                break
        if travelled < shift and len(span) < self.past.maxlen:
            return []
        if travelled < 0.5 * shift:
            return []  # too little parallax over the whole buffer: no depth to be had
        self.measured = True
        self.last_shift = travelled
        out = self._detect(span[j], now, span[j:])
        near = [float(np.linalg.norm(e.center - now.pos)) - e.radius for e in out]
        self.near = min(near) if near else None
        return out

    def _detect(self, then: _Past, now: _Past, span: list[_Past]) -> list[SphereEstimate]:
        import cv2

        prm = self.params
        spec = self.spec
        dt = now.t - then.t
        v = np.mean([s.vel for s in span[1:]], axis=0)
        rc = camera_to_world(now.att)
        t_cam = rc.T @ (v * dt)
        flow = translational_flow(spec, then.image, now.image, then.att, now.att, prm.flow)
        a = parallax_basis(spec, t_cam)
        rho, aa = inverse_depth(flow, a)
        depth_room = self.room.geometry(now.pos, now.att)[0].reshape(rho.shape)
        rho_room = 1.0 / depth_room
        norm_a = np.sqrt(aa)
        with np.errstate(divide="ignore", invalid="ignore"):
            resid = (rho - rho_room) * norm_a  # a . (flow - a rho_room) / |a|
        ent = local_entropy(now.image, prm.entropy_window, prm.entropy_bins)
        textured = (ent >= prm.min_entropy) & np.isfinite(resid)
        # local means over textured pixels: resid_s = box(w resid) / box(w)
        w = textured.astype(np.float32)
        box = (prm.smooth, prm.smooth)
        wsum = cv2.boxFilter(w, -1, box, normalize=False) + 1e-6
        resid_s = cv2.boxFilter(np.where(textured, resid, 0.0).astype(np.float32), -1, box,
                                normalize=False) / wsum  # fmt: skip
        rho_s = cv2.boxFilter(np.where(textured, rho, 0.0).astype(np.float32), -1, box,
                              normalize=False) / wsum  # fmt: skip
        mask = (resid_s > prm.min_residual) & (rho_s * prm.closer > rho_room) & textured
        m8 = mask.astype(np.uint8)
        k3 = np.ones((3, 3), np.uint8)
        m8 = cv2.morphologyEx(m8, cv2.MORPH_OPEN, k3)
        m8 = cv2.morphologyEx(m8, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
        self.last_mask = m8.astype(bool)
        self.last_maps = {"resid": resid_s, "rho": rho_s, "rho_room": rho_room, "entropy": ent}
        count, labels, stats, _ = cv2.connectedComponentsWithStats(m8, connectivity=8)
        out = []
        for lab in range(1, count):
            if stats[lab, cv2.CC_STAT_AREA] < prm.min_pixels:
                continue
            est = self._sphere(labels == lab, flow, a, ent, now, v, rc, dt)
            if est is not None:
                out.append(est)
        return out

    def _sphere(self, blob, flow, a, ent, now: _Past, v, rc, dt) -> SphereEstimate | None:
        import cv2

        spec = self.spec
        f = spec.focal
        cx, cy = spec.principal
        ys, xs = np.nonzero(blob)
        (uc, vc), r_px = cv2.minEnclosingCircle(np.stack([xs, ys], 1).astype(np.float32))
        r_px = max(r_px - self.params.smooth // 2, 1.0)  # the box filter grew the blob
        u_c = np.array([(uc - cx) / f, (vc - cy) / f, 1.0])
        u_c /= np.linalg.norm(u_c)
        phi = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
        edge = np.stack([(uc + r_px * np.cos(phi) - cx) / f, (vc + r_px * np.sin(phi) - cy) / f,
                         np.ones_like(phi)], 1)  # fmt: skip
        edge /= np.linalg.norm(edge, axis=1, keepdims=True)
        alpha = float(np.mean(np.arccos(np.clip(edge @ u_c, -1.0, 1.0))))
        if not 0.0 < alpha < 1.4:
            return None
        # the disc's pixels within `inner` alpha of u
        prm = self.params
        unit = self.rays / self.ray_norm[..., None]
        cos_t = unit @ u_c
        inner = cos_t > math.cos(prm.inner * alpha)
        if np.count_nonzero(inner) < 8:
            return None
        theta = np.arccos(np.clip(cos_t[inner], -1.0, 1.0))
        sa2 = math.sin(alpha) ** 2
        h = np.cos(theta) - np.sqrt(np.maximum(sa2 - np.sin(theta) ** 2, 0.0))
        b = a[inner] * (self.ray_norm[inner] / h)[:, None]  # (k, 2)
        fl = flow[inner].astype(float)
        bb_i = np.einsum("ik,ik->i", b, b)
        keep = bb_i > 1e-9
        if np.count_nonzero(keep) < 8:
            return None
        # per pixel 1/D_i = b_i . flow_i / |b_i|^2; their |b_i|^2-weighted median is the range
        # (robust to the pixels whose flow the boundary's blur pulled towards the background)
        est = np.einsum("ik,ik->i", b[keep], fl[keep]) / bb_i[keep]
        wts = bb_i[keep]
        order = np.argsort(est)
        cum = np.cumsum(wts[order])
        inv_d = float(est[order][np.searchsorted(cum, 0.5 * cum[-1])])
        if inv_d <= 0:
            return None
        # its sigma: 1.4826 MAD x 1.2533 (the median's efficiency), over the independent
        # samples, one per flow window (winsize^2 pixels) of the fit
        mad = 1.4826 * float(np.median(np.abs(est - inv_d)))
        k_eff = max(len(est) / float(prm.flow.winsize**2), 1.0)
        sigma_inv_d = 1.2533 * mad / math.sqrt(k_eff)
        dist = 1.0 / inv_d
        if dist > prm.max_range:
            return None
        radius = dist * math.sin(alpha)
        if radius < prm.min_radius:
            return None
        sigma_d = sigma_inv_d * dist * dist
        sigma_alpha = 1.0 / f
        sigma_r = math.hypot(sigma_d * math.sin(alpha), dist * math.cos(alpha) * sigma_alpha)
        sigma_c = max(sigma_d, dist * sigma_alpha)
        u_world = rc @ u_c
        center = now.pos + dist * u_world
        room = self.room.scene
        if room.n_planes:
            free = np.einsum("pk,pk->p", room.plane_normals, center - room.plane_points)
            if free.min() < prm.free_share * radius:
                return None
        closing = float(v @ u_world)
        ttc = (dist - radius) / closing if closing > 1e-6 else math.inf
        # affine fit of the flow over the disc: tr(A) = 2 T_z rho for a fronto-parallel surface
        px = np.stack([self.rays[inner][:, 0] * f, self.rays[inner][:, 1] * f,
                       np.ones(len(fl))], 1)  # fmt: skip
        coef, *_ = np.linalg.lstsq(px, fl, rcond=None)
        div = float(coef[0, 0] + coef[1, 1])
        ttc_div = 2.0 * dt / div if div > 1e-9 else math.inf
        return SphereEstimate(
            center=center, radius=radius, sigma_center=sigma_c, sigma_radius=sigma_r,
            ttc=ttc, ttc_div=ttc_div, pixel=np.array([uc, vc]), radius_px=float(r_px),
            pixels=int(len(xs)), entropy=float(ent[blob].mean()),
        )  # fmt: skip


__all__ = ["DetectorParams", "SphereDetector", "SphereEstimate"]
