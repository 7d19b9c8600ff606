"""Numba kernels of the core's own math (the ``fast`` extra); importing this module requires
numba (see :func:`flocking.core.compiled.numba_available`)."""

from __future__ import annotations

from flocking.core.compiled import kernel


@kernel
def max_sq_displacement(q, q_ref):
    """``max_i ||q_i - q_ref_i||^2`` [m^2]: the Verlet lists' rebuild test."""
    n, dim = q.shape
    best = 0.0
    for ii in range(n):
        s2 = 0.0
        for d in range(dim):
            s2 += (q[ii, d] - q_ref[ii, d]) ** 2
        best = max(best, s2)
    return best
