"""Sigma-norm, bump function and the action functions of Olfati-Saber (2006), Sec. II and IV.

Every function is elementwise or acts on the last axis, so it applies to all pairs at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def sigma_norm(z: ArrayLike, eps: float) -> FloatArray:
    """Sigma-norm of vectors along the last axis.

    ``||z||_sigma = (sqrt(1 + eps ||z||^2) - 1) / eps`` (Olfati-Saber eq. 8).

    Parameters
    ----------
    z : (..., dim) array_like, [m]
    eps : float, > 0, [1/m]

    Returns
    -------
    (...,) ndarray, [m]
    """
    z = np.asarray(z, dtype=float)
    return (np.sqrt(1.0 + eps * np.einsum("...i,...i->...", z, z)) - 1.0) / eps


def sigma_norm_of_length(s: ArrayLike, eps: float) -> FloatArray:
    """Sigma-norm of a vector of Euclidean length ``s`` (elementwise), [m]."""
    s = np.asarray(s, dtype=float)
    return (np.sqrt(1.0 + eps * s * s) - 1.0) / eps


def sigma_grad(z: ArrayLike, eps: float) -> FloatArray:
    """Gradient of the sigma-norm, ``z / sqrt(1 + eps ||z||^2)`` (eq. 3 of the FMOA paper).

    Parameters
    ----------
    z : (..., dim) array_like, [m]

    Returns
    -------
    (..., dim) ndarray, [dimensionless]
    """
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + eps * np.einsum("...i,...i->...", z, z))[..., None]


def sigma_1(z: ArrayLike) -> FloatArray:
    """Scalar ``sigma_1(z) = z / sqrt(1 + z^2)``, elementwise."""
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + z * z)


def sigma_1_vec(z: ArrayLike) -> FloatArray:
    """Vector ``sigma_1(z) = z / sqrt(1 + ||z||^2)`` along the last axis (FMOA paper eq. 2)."""
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + np.einsum("...i,...i->...", z, z))[..., None]


def bump(z: ArrayLike, h: float) -> FloatArray:
    """Bump function ``rho_h`` (Olfati-Saber eq. 10).

    ``rho_h(z) = 1`` on ``[0, h)``, ``(1 + cos(pi (z - h) / (1 - h))) / 2`` on ``[h, 1]``,
    ``0`` otherwise.

    Parameters
    ----------
    z : array_like, [dimensionless]
    h : float, in (0, 1)
    """
    z = np.asarray(z, dtype=float)
    out = np.zeros_like(z)
    out[(z >= 0.0) & (z < h)] = 1.0
    mid = (z >= h) & (z <= 1.0)
    out[mid] = 0.5 * (1.0 + np.cos(np.pi * (z[mid] - h) / (1.0 - h)))
    return out


def phi(z: ArrayLike, a: float, b: float) -> FloatArray:
    """Uneven sigmoid ``phi(z) = ((a + b) sigma_1(z + c) + (a - b)) / 2``.

    ``c = |a - b| / sqrt(4ab)``.

    Requires ``0 < a <= b`` so that ``phi(0) = 0`` (Olfati-Saber eq. 15).
    """
    c = abs(a - b) / np.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(np.asarray(z, dtype=float) + c) + (a - b))


def phi_alpha(
    z: ArrayLike, r_alpha: float, d_alpha: float, h: float, a: float, b: float
) -> FloatArray:
    """Pairwise action ``phi_alpha(z) = rho_h(z / r_alpha) phi(z - d_alpha)`` (eq. 15).

    Parameters
    ----------
    z : array_like
        Sigma-norm distances ``||q_j - q_i||_sigma``, [m].
    r_alpha, d_alpha : float
        ``||r||_sigma`` and ``||d||_sigma``, [m].
    """
    z = np.asarray(z, dtype=float)
    return bump(z / r_alpha, h) * phi(z - d_alpha, a, b)


def phi_beta(z: ArrayLike, d_beta: float, h: float) -> FloatArray:
    """Repulsive action ``phi_beta(z) = rho_h(z / d_beta) (sigma_1(z - d_beta) - 1)`` (eq. 56).

    Parameters
    ----------
    z : array_like
        Sigma-norm distances to the beta-agents, [m].
    d_beta : float
        ``||d'||_sigma``, [m].
    """
    z = np.asarray(z, dtype=float)
    return bump(z / d_beta, h) * (sigma_1(z - d_beta) - 1.0)
