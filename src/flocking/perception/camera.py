"""The simulated camera: a pinhole on the body's +x axis, its intrinsics and its frame.

Frames (:mod:`flocking.quad.rotation`): the body is FLU, the world ENU, ``R(att)`` maps body to
world. The camera frame is the usual computer-vision one, ``x_c`` right, ``y_c`` down, ``z_c``
along the optical axis, so with the optical axis on the body's +x::

    x_c = -y_b,   y_c = -z_b,   z_c = x_b        (C = CAM_TO_BODY, v_b = C v_c)

A pixel ``(u, v)`` (column, row; centre of the top-left pixel at (0, 0)) sees the ray
``v_c = ((u - c_x) / f, (v - c_y) / f, 1)``, with ``f = (W / 2) / tan(hfov / 2)`` and
``c = ((W - 1) / 2, (H - 1) / 2)``: square pixels, so the vertical field of view follows from the
aspect ratio. The projection is ``x ~ K X_c``, ``K = [[f, 0, c_x], [0, f, c_y], [0, 0, 1]]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flocking.quad import rotation

#: Camera axes in body coordinates (columns: x_c, y_c, z_c): v_body = CAM_TO_BODY @ v_cam.
CAM_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class CameraError(ValueError):
    """A camera setting outside its domain; the message names the setting and the range."""


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera.

    Attributes
    ----------
    width, height : int, [px]
        Image size (> 0).
    hfov_deg : float, [deg]
        Horizontal field of view, in (0, 180).
    fps : float, [Hz]
        Frame rate (> 0).
    noise_sigma : float, [gray levels]
        Standard deviation of the additive Gaussian gray noise (>= 0).
    """

    width: int = 160
    height: int = 120
    hfov_deg: float = 90.0
    fps: float = 30.0
    noise_sigma: float = 2.0

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
                raise CameraError(f"{name}: must be a whole number of pixels > 0, got {v!r}")
        if not (math.isfinite(self.hfov_deg) and 0.0 < self.hfov_deg < 180.0):
            raise CameraError(f"hfov_deg: must lie in (0, 180) degrees, got {self.hfov_deg!r}")
        if not (math.isfinite(self.fps) and self.fps > 0.0):
            raise CameraError(f"fps: must be > 0 Hz, got {self.fps!r}")
        if not (math.isfinite(self.noise_sigma) and self.noise_sigma >= 0.0):
            raise CameraError(f"noise_sigma: must be >= 0 gray levels, got {self.noise_sigma!r}")

    @property
    def focal(self) -> float:
        """Focal length ``f = (W / 2) / tan(hfov / 2)`` [px]."""
        return 0.5 * self.width / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def principal(self) -> tuple[float, float]:
        """Principal point ``(c_x, c_y)`` [px]."""
        return (0.5 * (self.width - 1), 0.5 * (self.height - 1))

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3)."""
        cx, cy = self.principal
        f = self.focal
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def pixel_rays(self) -> np.ndarray:
        """Rays of all pixels in camera coordinates, scaled so that ``z_c = 1``.

        Returns
        -------
        (H, W, 3) ndarray
            ``((u - c_x) / f, (v - c_y) / f, 1)``; a point at optical depth ``Z`` [m] on the ray
            of pixel ``(u, v)`` is ``Z * rays[v, u]``.
        """
        cx, cy = self.principal
        f = self.focal
        u = (np.arange(self.width) - cx) / f
        v = (np.arange(self.height) - cy) / f
        rays = np.empty((self.height, self.width, 3))
        rays[..., 0] = u[None, :]
        rays[..., 1] = v[:, None]
        rays[..., 2] = 1.0
        return rays


def camera_to_world(att: np.ndarray) -> np.ndarray:
    """Rotation from camera to world coordinates, ``R(att) C``.

    Parameters
    ----------
    att : (..., 4) ndarray
        Body FLU -> world ENU quaternions ``(w, x, y, z)``.

    Returns
    -------
    (..., 3, 3) ndarray
    """
    return rotation.to_matrix(np.asarray(att, dtype=float)) @ CAM_TO_BODY


def project(spec: CameraSpec, pos: np.ndarray, att: np.ndarray, points: np.ndarray):
    """Pixel coordinates and optical depth of world points, for one camera pose.

    Parameters
    ----------
    pos : (3,) ndarray, [m]
    att : (4,) ndarray
    points : (k, 3) ndarray, [m]

    Returns
    -------
    uv : (k, 2) ndarray, [px]
    depth : (k,) ndarray, [m]
        Optical depth ``z_c``; points behind the camera have ``depth <= 0``.
    """
    rc = camera_to_world(att)
    xc = (np.asarray(points, dtype=float) - pos) @ rc  # R^T (X - p), row-wise
    z = xc[:, 2]
    cx, cy = spec.principal
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([spec.focal * xc[:, 0] / z + cx, spec.focal * xc[:, 1] / z + cy], axis=1)
    return uv, z


__all__ = ["CAM_TO_BODY", "CameraError", "CameraSpec", "camera_to_world", "project"]
