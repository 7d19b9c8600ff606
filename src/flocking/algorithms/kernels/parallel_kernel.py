"""Numba kernels of the per-pair sums on both cores (``prange`` over agents), for large flocks.

Each pair list is turned, once per Verlet rebuild, into per-agent neighbour lists
(:func:`csr_of_pairs`, a stable counting sort: each agent's neighbours in pair-list order). Every
agent's sums then run over its own list in that fixed order, so the results do not depend on the
number of threads (bit for bit); against the serial pair kernels of
:mod:`flocking.algorithms.kernels.pairs` they differ only in the order of the additions
(rounding). Importing this module requires numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from flocking.algorithms.kernels.geometry import sq_dist
from flocking.algorithms.kernels.pairs import _bump, _sigma_1, formed_pair
from flocking.core.compiled import kernel


@kernel
def csr_of_pairs(i, j, n):
    """Per-agent neighbour lists of the pairs ``(i, j)``: ``start`` (n + 1,) and ``nb`` (2m,),
    agent ``a``'s neighbours being ``nb[start[a]:start[a + 1]]`` in pair-list order."""
    m = i.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    for t in range(m):
        start[i[t] + 1] += 1
        start[j[t] + 1] += 1
    for a in range(n):
        start[a + 1] += start[a]
    fill = start[:-1].copy()
    nb = np.empty(2 * m, dtype=np.intp)
    for t in range(m):
        nb[fill[i[t]]] = j[t]
        fill[i[t]] += 1
        nb[fill[j[t]]] = i[t]
        fill[j[t]] += 1
    return start, nb


@kernel(parallel=True)
def alpha_and_damping(q, p, start, nb, r, eps, r_alpha, d_alpha, h, a, b, c1, c2, out, w_out):
    """``u_alpha`` into ``out`` (n, dim) and ``sum_j a_ij`` into ``w_out`` (n,), per agent over
    its neighbour list (``pairs.alpha_pairs`` and ``safety_kernel.alpha_damping_pairs``)."""
    n, dim = q.shape
    r2 = r * r
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    for ii in prange(n):
        w = 0.0
        for s in range(start[ii], start[ii + 1]):
            jj = nb[s]
            s2 = 0.0
            for d in range(dim):
                x = q[jj, d] - q[ii, d]
                s2 += x * x
            if s2 > r2:
                continue
            root = math.sqrt(1.0 + eps * s2)
            z = (root - 1.0) / eps
            rho = _bump(z / r_alpha, h)
            if rho == 0.0:
                continue
            w += rho
            phi = 0.5 * ((a + b) * _sigma_1(z - d_alpha + c) + (a - b))
            g = c1 * rho * phi / root
            m = c2 * rho
            for d in range(dim):
                out[ii, d] += g * (q[jj, d] - q[ii, d]) + m * (p[jj, d] - p[ii, d])
        w_out[ii] = w


@kernel(parallel=True)
def formed_csr(q, p, start, nb, radius, d_lat, delta_d, delta_v, out):
    """``pairs.formed_pairs`` per agent: ``out[a]`` when some neighbour is within ``radius`` at
    ``d +- delta_d`` with a velocity within ``delta_v``."""
    n = q.shape[0]
    for ii in prange(n):
        for s in range(start[ii], start[ii + 1]):
            if formed_pair(q, p, ii, nb[s], radius, d_lat, delta_d, delta_v):
                out[ii] = True
                break


@kernel(parallel=True)
def pair_minimum(q, start, nb, ds2):
    """Smallest squared pair distance and the number of pairs below ``ds2`` (each pair once)."""
    n = q.shape[0]
    best = np.full(n, np.inf)
    count = np.zeros(n, dtype=np.int64)
    for ii in prange(n):
        for s in range(start[ii], start[ii + 1]):
            jj = nb[s]
            if jj <= ii:
                continue
            s2 = sq_dist(q, ii, jj)
            if s2 < ds2:
                count[ii] += 1
            if s2 < best[ii]:
                best[ii] = s2
    low = np.inf
    total = 0
    for ii in range(n):
        total += count[ii]
        if best[ii] < low:
            low = best[ii]
    return low, total


@kernel(parallel=True)
def any_pair_within_csr(q, start, nb, reach):
    """``safety_kernel.any_pair_within`` over the neighbour lists."""
    n = q.shape[0]
    r2 = reach * reach
    hit = np.zeros(n, dtype=np.bool_)
    for ii in prange(n):
        for s in range(start[ii], start[ii + 1]):
            jj = nb[s]
            if jj <= ii:
                continue
            if sq_dist(q, ii, jj) < r2:
                hit[ii] = True
                break
    return hit.any()
