"""Numba kernel of FMOA's decision: :func:`flocking.algorithms.fmoa.decide` with
:func:`flocking.algorithms.fmoa_geometry.escape_nearest_first`, one pass over the agents.

It computes the same tests and the same turns, in the same order, as the numpy code (which stays
the reference the tests compare against), but without the hundred small numpy calls a step of the
numpy version costs, which dominate at small n. Pairs are grouped by agent with a stable counting
sort, so "the nearest danger circle" breaks ties as the numpy code does (first pair in list order).
The escape loop keeps the numpy version's global iteration cap (the number of cone intervals met,
over all turning agents, plus one), so that even a pathological configuration gives the same
answer. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.algorithms.fmoa_cases import (  # noqa: E402  (plain ints and floats)
    CONE_TOL,
    EDGE_TOL,
    FORMED,
    PERP_TOL,
    A,
    B,
    C,
    D,
)
from flocking.algorithms.fmoa_cases import ESCAPE_MARGIN as MARGIN
from flocking.core.compiled import inner_kernel, kernel


@inner_kernel
def _dot(x, y):
    s = 0.0
    for c in range(x.shape[0]):
        s += x[c] * y[c]
    return s


@inner_kernel
def _norm(x):
    return math.sqrt(_dot(x, x))


@inner_kernel
def _in_cone(v, unit, alpha):
    """``fmoa_geometry.in_cone`` for one vector."""
    nv = _norm(v)
    return nv > 0 and _dot(v, unit) > nv * math.cos(alpha) + CONE_TOL * nv


@inner_kernel
def _perp_unit(axis, cand1, cand2, n_cand, out):
    """``fmoa_geometry.perpendicular_unit`` for one axis and up to two candidates."""
    dim = axis.shape[0]
    for k in range(n_cand):
        cand = cand1 if k == 0 else cand2
        ca = _dot(cand, axis)
        nn = 0.0
        for c in range(dim):
            out[c] = cand[c] - ca * axis[c]
            nn += out[c] * out[c]
        nn = math.sqrt(nn)
        cn = _norm(cand)
        if nn > PERP_TOL * max(cn, 1e-300) and cn > 0:
            for c in range(dim):
                out[c] = out[c] / nn
            return
    if dim == 2:
        out[0] = -axis[1]
        out[1] = axis[0]
        return
    pick = 0
    for c in range(1, dim):
        if abs(axis[c]) < abs(axis[pick]):
            pick = c
    ea = axis[pick]
    nn = 0.0
    for c in range(dim):
        out[c] = (1.0 if c == pick else 0.0) - ea * axis[c]
        nn += out[c] * out[c]
    nn = math.sqrt(nn)
    for c in range(dim):
        out[c] = out[c] / nn


@inner_kernel
def _intervals(rows, start, order, unit, alpha, gap, limit, e1, e2, cen, half, ivl_start):
    """Cone intervals in each row's escape plane; returns their total count."""
    total = 0
    for t in range(rows.shape[0]):
        i = rows[t]
        ivl_start[t] = total
        for s in range(start[i], start[i + 1]):
            k = order[s]
            if gap[k] > limit:
                continue
            aa = _dot(unit[k], e1[t])
            bb = _dot(unit[k], e2[t])
            m = math.hypot(aa, bb)
            cos_a = math.cos(alpha[k])
            if m > cos_a:
                cen[total] = math.atan2(bb, aa)
                half[total] = math.acos(min(max(cos_a / max(m, 1e-300), -1.0), 1.0))
                total += 1
    ivl_start[rows.shape[0]] = total
    return total


@inner_kernel
def _escape(rows, start, order, unit, alpha, gap, limit, direction, e1, out, blocked):
    """``escape_cones`` for the agents ``rows`` with pairs of ``gap <= limit``."""
    k = rows.shape[0]
    dim = direction.shape[1]
    e2 = np.empty((k, dim))
    empty = np.zeros(dim)
    for t in range(k):
        _perp_unit(e1[t], direction[t], empty, 1, e2[t])
    n_pairs = 0
    for t in range(k):
        n_pairs += start[rows[t] + 1] - start[rows[t]]
    cen = np.empty(n_pairs)
    half = np.empty(n_pairs)
    ivl_start = np.empty(k + 1, dtype=np.int64)
    total = _intervals(rows, start, order, unit, alpha, gap, limit, e1, e2, cen, half, ivl_start)
    for t in range(k):
        theta = math.atan2(_dot(direction[t], e2[t]), _dot(direction[t], e1[t]))
        turned = 0.0
        blk = False
        for _ in range(total + 1):
            need = 0.0
            inside = False
            for v in range(ivl_start[t], ivl_start[t + 1]):
                x = theta - cen[v]
                offset = math.atan2(math.sin(x), math.cos(x))
                if abs(offset) < half[v] - EDGE_TOL:
                    inside = True
                    need = max(need, half[v] - offset + MARGIN)
            if not inside:
                break
            theta += need
            turned += need
            if turned >= 2.0 * math.pi:
                blk = True
        blocked[t] = blk
        if blk:
            for c in range(dim):
                out[t, c] = direction[t, c]
        else:
            ct, st = math.cos(theta), math.sin(theta)
            for c in range(dim):
                out[t, c] = ct * e1[t, c] + st * e2[t, c]


@kernel
def fmoa_decide(q, p, formed, agent, unit, rho, danger, alpha, q_gamma, has_target, r):
    """FMOA's cases for all agents; see :func:`flocking.algorithms.fmoa.decide`.

    Parameters
    ----------
    q, p : (n, dim) ndarray, [m], [m/s]
    formed : (n,) bool ndarray
    agent, unit, rho, danger, alpha : the :class:`DangerPairs` arrays, (m,) and (m, dim)
    q_gamma : (n, dim) ndarray, [m], each agent's destination; ignored unless ``has_target``
    r : float, [m], detection range

    Returns
    -------
    case (n,) int8, turned (n,) bool, direction (n, dim), raw (n, dim)
    """
    n, dim = q.shape
    m = agent.shape[0]
    case = np.zeros(n, dtype=np.int8)
    turned = np.zeros(n, dtype=np.bool_)
    direction = np.zeros((n, dim))
    raw = np.zeros((n, dim))
    for i in range(n):
        if formed[i]:
            case[i] = FORMED
    if m == 0:
        return case, turned, direction, raw

    # stable counting sort of the pairs by agent
    start = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        start[agent[k] + 1] += 1
    for i in range(n):
        start[i + 1] += start[i]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for k in range(m):
        order[fill[agent[k]]] = k
        fill[agent[k]] += 1

    gap = np.empty(m)
    for k in range(m):
        gap[k] = rho[k] - danger[k]

    rows = np.empty(n, dtype=np.int64)
    e1 = np.empty((n, dim))
    new_dir = np.empty((n, dim))
    new_raw = np.empty((n, dim))
    g = np.zeros(dim)
    g_unit = np.zeros(dim)
    side = np.empty(dim)
    n_rows = 0
    for i in range(n):
        if start[i] == start[i + 1]:
            continue
        if has_target:
            for c in range(dim):
                g[c] = q_gamma[i, c] - q[i, c]
        g_norm = _norm(g)
        for c in range(dim):
            g_unit[c] = g[c] / max(g_norm, 1e-300)
        gov = -1
        gov_d = -1
        gov_in = False
        gov_front = False
        for s in range(start[i], start[i + 1]):
            k = order[s]
            g_in = has_target and _in_cone(g, unit[k], alpha[k])
            g_front = False
            if g_in:
                # ray_hits_disc_after: first crossing of the danger circle along the ray to q_gamma
                bb = 0.0
                cc = 0.0
                for c in range(dim):
                    o = unit[k, c] * rho[k]
                    bb += o * g_unit[c]
                    cc += o * o
                cc -= danger[k] * danger[k]
                disc = bb * bb - cc
                hit = bb - math.sqrt(max(disc, 0.0)) if disc >= 0 else np.inf
                if cc <= 0:
                    hit = 0.0
                elif hit < 0:
                    hit = np.inf
                g_front = g_norm < hit
            if _in_cone(p[i], unit[k], alpha[k]):
                if gov < 0 or gap[k] < gap[gov]:
                    gov = k
                    gov_in = g_in
                    gov_front = g_front
            elif (
                g_in
                and not g_front
                and _dot(p[i], unit[k]) > 0
                and (gov_d < 0 or gap[k] < gap[gov_d])
            ):
                gov_d = k  # case (d) candidate: destination behind, p approaching
        has = gov >= 0
        if not has and (gov_d < 0 or formed[i]):
            continue
        k = gov if has else gov_d
        if formed[i]:
            sub = FORMED
        elif not has:
            sub = D
        elif not has_target:
            sub = C
        elif not gov_in:
            sub = A
        elif gov_front:
            sub = B
        else:
            sub = C
        case[i] = sub
        if sub == B or (formed[i] and not has):
            continue
        _perp_unit(unit[k], p[i], g, 2, side)
        length = math.sqrt(max(rho[k] * rho[k] - danger[k] * danger[k], 0.0))
        ca, sa = math.cos(alpha[k]), math.sin(alpha[k])
        nn = 0.0
        for c in range(dim):
            t = ca * unit[k, c] + sa * side[c]
            if sub == A:
                new_dir[n_rows, c] = g[c]
                new_raw[n_rows, c] = g[c]
            else:
                new_dir[n_rows, c] = t
                new_raw[n_rows, c] = t * length
            nn += new_dir[n_rows, c] * new_dir[n_rows, c]
        nn = max(math.sqrt(nn), 1e-300)
        for c in range(dim):
            new_dir[n_rows, c] /= nn
            e1[n_rows, c] = unit[k, c]
        rows[n_rows] = i
        n_rows += 1

    rows = rows[:n_rows]
    out = np.empty((n_rows, dim))
    blocked = np.zeros(n_rows, dtype=np.bool_)
    _escape(rows, start, order, unit, alpha, gap, np.inf, new_dir[:n_rows], e1[:n_rows], out,
            blocked)  # fmt: skip
    for limit in (0.5 * r, 0.25 * r, 0.0):
        nb = 0
        for t in range(n_rows):
            if blocked[t]:
                nb += 1
        if nb == 0:
            break
        idx = np.empty(nb, dtype=np.int64)
        nb = 0
        for t in range(n_rows):
            if blocked[t]:
                idx[nb] = t
                nb += 1
        sub_out = np.empty((nb, dim))
        sub_blk = np.zeros(nb, dtype=np.bool_)
        _escape(rows[idx], start, order, unit, alpha, gap, limit, new_dir[idx], e1[idx], sub_out,
                sub_blk)  # fmt: skip
        for t in range(nb):
            out[idx[t]] = sub_out[t]
            blocked[idx[t]] = sub_blk[t]
    for t in range(n_rows):
        i = rows[t]
        turned[i] = True
        for c in range(dim):
            direction[i, c] = -e1[t, c] if blocked[t] else out[t, c]
            raw[i, c] = new_raw[t, c]
    return case, turned, direction, raw
