"""Optical flow with the rotation removed, and the inverse depth it implies.

Rotation (the infinite homography). A world direction ``w`` is seen at ``x_k ~ K R_k^T w`` in
frame ``k`` (``R_k`` camera -> world, :func:`~flocking.perception.camera.camera_to_world`), so
pixels of the earlier frame ``j`` map to the current orientation by

    x_k ~ H x_j,   H = K R_k^T R_j K^{-1},

exact for points at infinity and for any point under pure rotation. Warping frame ``j`` by
``H`` leaves only the flow of the translation.

Translation. With the camera displaced by ``T`` (current camera coordinates) between the two
frames, a static point at current optical depth ``Z`` and at pixel offset ``(x, y)`` from the
principal point of the warped earlier frame moves by exactly

    (du, dv) = ((x T_z - f T_x), (y T_z - f T_y)) / Z = a(x, y) rho,   rho = 1 / Z,

so each pixel's flow gives its inverse depth by least squares along ``a``,
``rho_hat = a . flow / |a|^2``, reliable where ``|a|`` is large (far from the focus of
expansion ``f (T_x, T_y) / T_z``). The flow predicted for a known plane is ``a rho_plane``; the
residual ``flow - a rho_plane`` is what the known room does not explain.

Flow: OpenCV's dense Farneback (polynomial expansion, Farneback 2003) between the warped earlier
frame and the current one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.perception.camera import CameraSpec, camera_to_world


def derotation(spec: CameraSpec, att_from: np.ndarray, att_to: np.ndarray) -> np.ndarray:
    """The infinite homography ``H = K R_to^T R_from K^{-1}`` (3, 3) from one attitude's image
    to another's."""
    k = spec.K
    r = camera_to_world(att_to).T @ camera_to_world(att_from)
    return k @ r @ np.linalg.inv(k)


@dataclass(frozen=True)
class FlowParams:
    """Farneback's settings (OpenCV's names) for 160 x 120 to 320 x 240 images."""

    pyr_scale: float = 0.5
    levels: int = 3
    winsize: int = 7
    iterations: int = 3
    poly_n: int = 5
    poly_sigma: float = 1.1


def translational_flow(
    spec: CameraSpec,
    earlier: np.ndarray,
    current: np.ndarray,
    att_earlier: np.ndarray,
    att_current: np.ndarray,
    params: FlowParams = FlowParams(),  # noqa: B008 (a frozen dataclass)
) -> np.ndarray:
    """Dense flow from the de-rotated earlier image to the current one.

    Parameters
    ----------
    earlier, current : (H, W) uint8 ndarray
    att_earlier, att_current : (4,) ndarray

    Returns
    -------
    (H, W, 2) float32 ndarray, [px]
        ``(du, dv)`` at each pixel of the de-rotated earlier image.
    """
    import cv2

    h = derotation(spec, att_earlier, att_current)
    warped = cv2.warpPerspective(earlier, h, (spec.width, spec.height), flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
    p = params
    return cv2.calcOpticalFlowFarneback(
        warped, current, None, p.pyr_scale, p.levels, p.winsize, p.iterations, p.poly_n,
        p.poly_sigma, 0,
    )  # fmt: skip


def parallax_basis(spec: CameraSpec, t_cam: np.ndarray) -> np.ndarray:
    """``a(x, y) = (x T_z - f T_x, y T_z - f T_y)`` of every pixel, [px m].

    Parameters
    ----------
    t_cam : (3,) ndarray, [m]
        The camera's displacement between the two frames, current camera coordinates.

    Returns
    -------
    (H, W, 2) ndarray
    """
    f = spec.focal
    rays = spec.pixel_rays()
    a = np.empty(rays.shape[:2] + (2,))
    a[..., 0] = f * (rays[..., 0] * t_cam[2] - t_cam[0])
    a[..., 1] = f * (rays[..., 1] * t_cam[2] - t_cam[1])
    return a


def inverse_depth(flow: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``rho_hat = a . flow / |a|^2`` [1/m] and ``|a|^2`` [px^2 m^2] (its weight), (H, W)."""
    aa = np.einsum("...k,...k->...", a, a)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.einsum("...k,...k->...", a, flow) / aa
    return np.where(aa > 0, rho, 0.0), aa


__all__ = ["FlowParams", "derotation", "inverse_depth", "parallax_basis", "translational_flow"]
