"""Numba kernel of the whole step loop for the common case: many steps of the double integrator
under Olfati-Saber's law or FMOA, with the per-step monitors and the safety layer's screen, in one
call (so Python is entered once per recorded frame, not once per step).

Each step does, in the order of :meth:`flocking.engine.stepper.Stepper.step`: the Verlet lists'
rebuild test, the obstacle, collision and motion monitors, the law (the same kernels as the
numba backend, the same sums in the same order), the plant's implicit or explicit update, the
redirect, the after-rule term, the actuator limits, the safety layer's screen, then
``q+ = q + p+ dt`` and the path. The kernel returns before finishing a step in two cases that the
Python driver (:mod:`flocking.engine.compiled_loop`) handles with the reference code:

- ``REBUILD``: the lists must be rebuilt (nothing of that step done yet);
- ``FILTER``: the safety screen cannot rule out a binding constraint (or a velocity is not
  finite): the monitors and the law are done and the proposed velocities are in ``p_next``; the
  driver applies :class:`flocking.engine.safety.SafetyFilter` and finishes the step.

Importing this module requires numba.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.algorithms.kernels import fmoa_kernel, pairs, parallel_kernel, safety_kernel
from flocking.algorithms.kernels.geometry import centre_dist, row_norm, sq_dist, wall_height
from flocking.core import kernels as core_kernels
from flocking.core.compiled import inner_copy, inner_kernel, kernel

# The kernels that Python calls too, through their uncached twins (see inner_kernel): the loop
# kernel's cache entry is then made in one piece, whatever the cache already holds.
fmoa_decide = inner_copy(fmoa_kernel.fmoa_decide)
alpha_pairs = inner_copy(pairs.alpha_pairs)
beta_obstacles = inner_copy(pairs.beta_obstacles)
formed_pairs = inner_copy(pairs.formed_pairs)
gamma_all = inner_copy(pairs.gamma_all)
alpha_and_damping = inner_copy(parallel_kernel.alpha_and_damping)
any_pair_within_csr = inner_copy(parallel_kernel.any_pair_within_csr)
formed_csr = inner_copy(parallel_kernel.formed_csr)
pair_minimum = inner_copy(parallel_kernel.pair_minimum)
alpha_damping_pairs = inner_copy(safety_kernel.alpha_damping_pairs)
any_pair_within = inner_copy(safety_kernel.any_pair_within)
any_sphere_within = inner_copy(safety_kernel.any_sphere_within)
any_wall_within = inner_copy(safety_kernel.any_wall_within)
max_speed = inner_copy(safety_kernel.max_speed)
max_sq_displacement = inner_copy(core_kernels.max_sq_displacement)

OK, REBUILD, FILTER = 0, 1, 2
LAW_OS, LAW_FMOA = 0, 1
MAG_WORK, MAG_EUCLIDEAN, MAG_SIGMA = 0, 1, 2
SAFETY_TOL = 1e-9  # flocking.engine.safety.TOL
SCREEN_WIDE = 1.0 + 1e-6  # flocking.engine.safety.might_bind's widening

# indices into the float parameter vector ``fp``
(
    F_R,
    F_EPS,
    F_R_ALPHA,
    F_D_ALPHA,
    F_H_ALPHA,
    F_A,
    F_B,
    F_C1A,
    F_C2A,
    F_R_PRIME,
    F_D_BETA,
    F_H_BETA,
    F_C1B,
    F_C2B,
    F_C1G,
    F_C2G,
    F_D,
    F_DELTA_D,
    F_DELTA_V,
    F_R_SAFE,
    F_STALL_SPEED,
    F_MAX_ACCEL,
    F_MAX_SPEED,
    F_D_SAFE,
    F_SPHERE_REACH,
    F_MONITOR_REACH,
    F_SKIN,
    F_RATE,
    F_SWEEPS,
    F_FILTER_MAX_SPEED,
    F_D_SAFE_FILTER,
) = range(31)
N_FP = 31

# indices into the int parameter vector ``ip``
(
    I_LAW,
    I_OBSTACLE_TERM,
    I_NAVIGATION,
    I_HAS_TARGET,
    I_BETA_AFTER,
    I_MAGNITUDE,
    I_STALL_PULL,
    I_IMPLICIT,
    I_SAFETY,
    I_MONITOR_OBSTACLES,
    I_PARALLEL,
) = range(11)
N_IP = 11

# indices into the running scalars ``acc``
(
    A_COLLISIONS,
    A_MIN_DISTANCE,
    A_PEAK_SPEED,
    A_PEAK_ACCEL,
    A_HAS_PREV,
    A_FILTER_STEPS,
    A_CORRECTED,
    A_FROZEN,
) = range(8)
N_ACC = 8


@inner_kernel
def _obstacle_monitor(q, sa, sk, centers, radii, wall_points, wall_normals, reach, clear, inside):
    """``ObstacleMonitor.before_step`` (``near_clearance`` from the sphere candidates)."""
    n = q.shape[0]
    c = np.full(n, np.inf)
    for t in range(sa.shape[0]):
        a = sa[t]
        k = sk[t]
        gap = centre_dist(q, a, centers, k) - radii[k]
        if gap < reach and gap < c[a]:
            c[a] = gap
    for w in range(wall_points.shape[0]):
        for a in range(n):
            h = wall_height(q, a, wall_points, wall_normals, w)
            if h < c[a]:
                c[a] = h
    for a in range(n):
        if c[a] < clear[a]:
            clear[a] = c[a]
        if c[a] < 0:
            inside[a] += 1


@inner_kernel
def _pair_minimum(q, i, j, ds2):
    """:func:`~flocking.algorithms.kernels.parallel_kernel.pair_minimum` over the pair list: the
    smallest squared pair distance [m^2] and the number of pairs below ``ds2``."""
    count = 0
    best = np.inf
    for t in range(i.shape[0]):
        s2 = sq_dist(q, i[t], j[t])
        if s2 < ds2:
            count += 1
        if s2 < best:
            best = s2
    return best, count


@inner_kernel
def _collision_monitor(low, total, radius, acc):
    """``CollisionMonitor.before_step`` from the listed pairs' smallest squared distance ``low``
    [m^2] and the number ``total`` of them closer than ``d_safe``."""
    acc[A_COLLISIONS] += total
    dist = math.sqrt(low)
    if dist <= radius and dist < acc[A_MIN_DISTANCE]:
        acc[A_MIN_DISTANCE] = dist


@inner_kernel
def _motion_monitor(p, p_prev, dt, acc):
    """``MotionMonitor.before_step``."""
    n, dim = p.shape
    if n == 0:
        return
    best = 0.0
    best_dv = 0.0
    for a in range(n):
        s2 = 0.0
        v2 = 0.0
        for d in range(dim):
            s2 += p[a, d] * p[a, d]
            x = p[a, d] - p_prev[a, d]
            v2 += x * x
        if s2 > best:
            best = s2
        if v2 > best_dv:
            best_dv = v2
    acc[A_PEAK_SPEED] = max(acc[A_PEAK_SPEED], math.sqrt(best))
    if acc[A_HAS_PREV] != 0.0:
        acc[A_PEAK_ACCEL] = max(acc[A_PEAK_ACCEL], math.sqrt(best_dv) / dt)
    for a in range(n):
        for d in range(dim):
            p_prev[a, d] = p[a, d]
    acc[A_HAS_PREV] = 1.0


@inner_kernel
def _danger_pairs(q, sa, sk, centers, radii, r_safe, r):
    """``fmoa_geometry.danger_pairs`` from the sphere candidates: agent, unit, rho, D, alpha."""
    dim = q.shape[1]
    m = sa.shape[0]
    reach = r + r_safe
    keep = np.zeros(m, dtype=np.bool_)
    rho_all = np.empty(m)
    count = 0
    for t in range(m):
        a = sa[t]
        k = sk[t]
        dist = centre_dist(q, a, centers, k)
        rho_all[t] = dist
        if dist - radii[k] <= reach and dist - (radii[k] + r_safe) <= r:
            keep[t] = True
            count += 1
    agent = np.empty(count, dtype=np.intp)
    unit = np.empty((count, dim))
    rho = np.empty(count)
    danger = np.empty(count)
    alpha = np.empty(count)
    u = 0
    for t in range(m):
        if not keep[t]:
            continue
        a = sa[t]
        k = sk[t]
        dist = rho_all[t]
        agent[u] = a
        rho[u] = dist
        big_d = radii[k] + r_safe
        danger[u] = big_d
        guard = max(dist, 1e-300)
        for d in range(dim):
            unit[u, d] = (centers[k, d] - q[a, d]) / guard
        alpha[u] = math.asin(min(max(big_d / guard, 0.0), 1.0))
        u += 1
    return agent, unit, rho, danger, alpha


@inner_kernel
def _fmoa_redirect(
    q, p, p_next, i, j, start, nb, sa, sk, centers, radii, fp, ip, q_r, p_r, goal_full
):
    """``FMOA.redirect``: the velocities after the rule (n, dim) and the case labels (n,)."""
    n, dim = q.shape
    formed = np.zeros(n, dtype=np.bool_)
    if ip[I_PARALLEL] != 0:
        formed_csr(q, p, start, nb, fp[F_R], fp[F_D], fp[F_DELTA_D], fp[F_DELTA_V], formed)
    else:
        formed_pairs(q, p, i, j, fp[F_R], fp[F_D], fp[F_DELTA_D], fp[F_DELTA_V], formed)
    agent, unit, rho, danger, alpha = _danger_pairs(
        q, sa, sk, centers, radii, fp[F_R_SAFE], fp[F_R]
    )
    has_target = ip[I_HAS_TARGET] != 0
    # judged velocities (stall = "pull")
    judged = p_next
    stalled = np.zeros(n, dtype=np.bool_)
    any_stalled = False
    if ip[I_STALL_PULL] != 0 and has_target and n > 0:
        for a in range(n):
            if row_norm(p_next, a) < fp[F_STALL_SPEED]:
                stalled[a] = True
                any_stalled = True
        if any_stalled:
            judged = p_next.copy()
            c1 = fp[F_C1G]
            c2 = fp[F_C2G]
            pull = np.empty(dim)
            for a in range(n):
                if not stalled[a]:
                    continue
                s2 = 0.0
                for d in range(dim):
                    s2 += (q[a, d] - q_r[d]) ** 2
                root = math.sqrt(1.0 + s2)
                size2 = 0.0
                for d in range(dim):
                    pull[d] = -c1 * ((q[a, d] - q_r[d]) / root) - c2 * (p_r[d] - p_r[d])
                    size2 += pull[d] * pull[d]
                size = math.sqrt(size2)
                if not size > 0:
                    stalled[a] = False
                    continue
                cruise = size / c2 if c2 > 0 else 0.0
                speed_j = max(fp[F_STALL_SPEED], cruise)
                f = speed_j / size
                for d in range(dim):
                    judged[a, d] = pull[d] * f
    case, turned, direction, raw = fmoa_decide(
        q, judged, formed, agent, unit, rho, danger, alpha, goal_full, has_target, fp[F_R]
    )
    out = judged.copy()
    mag = ip[I_MAGNITUDE]
    eps = fp[F_EPS]
    for a in range(n):
        if not turned[a]:
            continue
        speed = row_norm(judged, a)
        if mag == MAG_WORK:
            along = 0.0
            b2 = 0.0
            for d in range(dim):
                along += (judged[a, d] - p[a, d]) * direction[a, d]
                b2 += p[a, d] * p[a, d]
            speed = min(speed, math.sqrt(b2) + max(along, 0.0))
            if any_stalled and stalled[a]:
                speed = max(speed, row_norm(judged, a))  # the stalled agent's floor
        elif mag == MAG_SIGMA:
            v_len = row_norm(raw, a)
            sig_v = (math.sqrt(1.0 + eps * v_len * v_len) - 1.0) / eps
            if sig_v > 0:
                sig_s = (math.sqrt(1.0 + eps * speed * speed) - 1.0) / eps
                speed = sig_s * v_len / max(sig_v, 1e-300)
        for d in range(dim):
            out[a, d] = speed * direction[a, d]
    if any_stalled:
        for a in range(n):
            if stalled[a] and not turned[a]:
                for d in range(dim):
                    out[a, d] = p_next[a, d]
    return out, case


@inner_kernel
def _screen(
    q, p, i, j, start, nb, parallel, sa, sk, centers, radii, wall_points, wall_normals, dt,
    d_safe, radius, sr,
):  # fmt: skip
    """``safety.max_speed_of`` and ``safety.might_bind``: True when the filter must run (or a
    velocity is not finite, which the reference filter refuses)."""
    n, dim = p.shape
    vmax = max_speed(p)
    if not math.isfinite(vmax):
        return True
    for a in range(n):  # a NaN row is not caught by the max above
        for d in range(dim):
            if not math.isfinite(p[a, d]):
                return True
    step = vmax * dt
    reach = (d_safe * (1.0 + SAFETY_TOL) + 2.0 * step) * SCREEN_WIDE
    if reach > radius:
        return True
    if parallel:
        if any_pair_within_csr(q, start, nb, reach):
            return True
    elif any_pair_within(q, i, j, reach):
        return True
    obs_reach = (0.5 * d_safe + step + SAFETY_TOL * d_safe) * SCREEN_WIDE
    if centers.shape[0] > 0:
        if obs_reach > sr:
            return True
        if any_sphere_within(q, sa, sk, centers, radii, obs_reach):
            return True
    return wall_points.shape[0] > 0 and any_wall_within(q, wall_points, wall_normals, obs_reach)


@inner_kernel
def _unit_or_axis(v, a, out_row):
    """``safety.unit_or_axis`` for one row: its norm, the unit row (first axis when zero)."""
    s = 0.0
    for d in range(v.shape[0]):
        s += v[d] * v[d]
    norm = math.sqrt(s)
    for d in range(v.shape[0]):
        out_row[d] = v[d] / norm if norm > 0 else (1.0 if d == 0 else 0.0)
    return norm


@inner_kernel
def _candidates(q, vmax, i, j, sa, sk, centers, radii, wall_points, wall_normals, dt, d_safe):
    """``safety.candidates``: pairs (ci, cj, dist, normal) and obstacle rows (agent, obstacle,
    h, normal), spheres first (in candidate order), then each wall's agents in index order."""
    n, dim = q.shape
    step = vmax * dt
    reach = d_safe * (1.0 + SAFETY_TOL) + 2.0 * step
    r2 = reach * reach
    pair_in = np.empty(i.shape[0], dtype=np.bool_)
    for t in range(i.shape[0]):
        pair_in[t] = sq_dist(q, i[t], j[t]) < r2
    m = np.count_nonzero(pair_in)
    ci = np.empty(m, dtype=np.intp)
    cj = np.empty(m, dtype=np.intp)
    dist = np.empty(m)
    nrm = np.empty((m, dim))
    v = np.empty(dim)
    u = 0
    for t in range(i.shape[0]):
        if pair_in[t]:
            ci[u] = i[t]
            cj[u] = j[t]
            for d in range(dim):
                v[d] = q[i[t], d] - q[j[t], d]
            dist[u] = _unit_or_axis(v, u, nrm[u])
            u += 1
    margin = 0.5 * d_safe
    obs_reach = step + SAFETY_TOL * d_safe
    n_s = centers.shape[0]
    n_w = wall_points.shape[0]
    gap = np.empty(sa.shape[0])  # surface gap, [m]
    for t in range(sa.shape[0]):
        gap[t] = centre_dist(q, sa[t], centers, sk[t]) - radii[sk[t]]
    height = np.empty((n_w, n))  # height over the wall less the margin, [m]
    for w in range(n_w):
        for a in range(n):
            height[w, a] = wall_height(q, a, wall_points, wall_normals, w) - margin
    n_rows = np.count_nonzero(gap < margin + obs_reach) + np.count_nonzero(height < obs_reach)
    agent = np.empty(n_rows, dtype=np.intp)
    obstacle = np.empty(n_rows, dtype=np.intp)
    hs = np.empty(n_rows)
    n_obs = np.empty((n_rows, dim))
    u = 0
    for t in range(sa.shape[0]):
        if gap[t] < margin + obs_reach:
            agent[u] = sa[t]
            obstacle[u] = sk[t]
            for d in range(dim):
                v[d] = q[sa[t], d] - centers[sk[t], d]
            _unit_or_axis(v, u, n_obs[u])
            hs[u] = gap[t] - margin
            u += 1
    for w in range(n_w):
        for a in range(n):
            if height[w, a] < obs_reach:
                agent[u] = a
                obstacle[u] = n_s + w
                hs[u] = height[w, a]
                for d in range(dim):
                    n_obs[u, d] = wall_normals[w, d]
                u += 1
    return ci, cj, dist, nrm, agent, obstacle, hs, n_obs


@inner_kernel
def _lists_cover(vmax, dt, d_safe, fp, n_spheres):
    """Whether the Verlet lists hold every candidate of ``safety.candidates`` at the speed
    ``vmax`` [m/s] (the pairs within ``r``, the spheres within the sphere reach)."""
    if d_safe * (1.0 + SAFETY_TOL) + 2.0 * vmax * dt > fp[F_R]:
        return False
    obs_reach = 0.5 * d_safe + vmax * dt + SAFETY_TOL * d_safe
    return not (n_spheres > 0 and obs_reach > fp[F_SPHERE_REACH])


@inner_kernel
def _filter(q, p_next, i, j, sa, sk, centers, radii, wall_points, wall_normals, dt, fp):
    """``safety.filter_velocities`` after its screen: ``(ok, p, corrected, frozen)``; ``ok`` is
    False when the Verlet lists do not cover the candidates (the reference then searches a tree)."""
    n, dim = q.shape
    d_safe = fp[F_D_SAFE_FILTER]
    vmax = max_speed(p_next)
    if not _lists_cover(vmax, dt, d_safe, fp, centers.shape[0]):
        return False, p_next, 0, 0
    ci, cj, dist, nrm, agent, obstacle, hs, n_obs = _candidates(
        q, vmax, i, j, sa, sk, centers, radii, wall_points, wall_normals, dt, d_safe
    )
    m = ci.shape[0]
    k = agent.shape[0]
    if m + k == 0:
        return True, p_next, 0, 0
    gamma = min(1.0, fp[F_RATE] * dt)
    b = np.empty(m)
    for t in range(m):
        b[t] = -gamma * (dist[t] - d_safe * (1.0 + SAFETY_TOL)) / dt
    b_obs = np.empty(k)
    for t in range(k):
        b_obs[t] = -gamma * (hs[t] - SAFETY_TOL * d_safe) / dt
    # averaged projections (safety.project), the sums in np.add.at's order
    p = p_next.copy()
    s = np.empty(m)
    s_obs = np.empty(k)
    corr = np.empty((n, dim))
    count = np.empty(n, dtype=np.int64)
    for _ in range(int(fp[F_SWEEPS])):
        any_on = False
        for t in range(m):
            x = 0.0
            for d in range(dim):
                x += nrm[t, d] * (p[ci[t], d] - p[cj[t], d])
            s[t] = b[t] - x
            if s[t] > 0:
                any_on = True
        for t in range(k):
            x = 0.0
            for d in range(dim):
                x += n_obs[t, d] * p[agent[t], d]
            s_obs[t] = b_obs[t] - x
            if s_obs[t] > 0:
                any_on = True
        if not any_on:
            break
        corr[:] = 0.0
        count[:] = 0
        for t in range(m):
            if s[t] > 0:
                for d in range(dim):
                    corr[ci[t], d] += 0.5 * s[t] * nrm[t, d]
                count[ci[t]] += 1
        for t in range(m):
            if s[t] > 0:
                for d in range(dim):
                    corr[cj[t], d] -= 0.5 * s[t] * nrm[t, d]
                count[cj[t]] += 1
        for t in range(k):
            if s_obs[t] > 0:
                for d in range(dim):
                    corr[agent[t], d] += s_obs[t] * n_obs[t, d]
                count[agent[t]] += 1
        for a in range(n):
            c = max(count[a], 1)
            for d in range(dim):
                p[a, d] += corr[a, d] / c
    corrected = 0
    cap = fp[F_FILTER_MAX_SPEED]
    for a in range(n):
        changed = False
        for d in range(dim):
            if p[a, d] != p_next[a, d]:
                changed = True
        if changed:
            corrected += 1
            if cap > 0:
                sp = 0.0
                for d in range(dim):
                    sp += p[a, d] * p[a, d]
                sp = math.sqrt(sp)
                if sp > cap:
                    f = cap / max(sp, 1e-300)
                    for d in range(dim):
                        p[a, d] = p[a, d] * f
    vmax2 = max_speed(p)
    if vmax2 > vmax:  # the projections sped someone up: widen the exact check
        if not _lists_cover(vmax2, dt, d_safe, fp, centers.shape[0]):
            return False, p_next, 0, 0
        ci, cj, dist, nrm, agent, obstacle, hs, n_obs = _candidates(
            q, vmax2, i, j, sa, sk, centers, radii, wall_points, wall_normals, dt, d_safe
        )
        m = ci.shape[0]
        k = agent.shape[0]
    frozen = np.zeros(n, dtype=np.bool_)
    n_s = centers.shape[0]
    qn = np.empty(dim)
    while True:
        bad = False
        for t in range(m):
            s2 = 0.0
            for d in range(dim):
                x = (q[ci[t], d] + p[ci[t], d] * dt) - (q[cj[t], d] + p[cj[t], d] * dt)
                s2 += x * x
            if math.sqrt(s2) < min(d_safe, dist[t]):
                frozen[ci[t]] = True
                frozen[cj[t]] = True
                bad = True
        for t in range(k):
            a = agent[t]
            for d in range(dim):
                qn[d] = q[a, d] + p[a, d] * dt
            ob = obstacle[t]
            if ob < n_s:
                s2 = 0.0
                for d in range(dim):
                    s2 += (qn[d] - centers[ob, d]) ** 2
                h_next = math.sqrt(s2) - radii[ob]
            else:
                h_next = 0.0
                for d in range(dim):
                    h_next += (qn[d] - wall_points[ob - n_s, d]) * n_obs[t, d]
            if h_next - 0.5 * d_safe < min(0.0, hs[t]):
                frozen[a] = True
                bad = True
        if not bad:
            break
        for a in range(n):
            if frozen[a]:
                for d in range(dim):
                    p[a, d] = 0.0
    n_frozen = 0
    for a in range(n):
        if frozen[a]:
            n_frozen += 1
    return True, p, corrected, n_frozen


@kernel
def run_steps(
    q,
    p,
    p_next_out,
    path,
    labels,
    t0,
    k0,
    dt,
    n_steps,
    i,
    j,
    start,
    nb,
    sa,
    sk,
    q_ref,
    centers,
    radii,
    wall_points,
    wall_normals,
    target_q,
    target_v,
    fp,
    ip,
    clear,
    inside,
    p_prev,
    acc,
):
    """Up to ``n_steps`` steps from step ``k0`` (time ``t0 + k0 dt``); ``q``, ``p`` (n, dim),
    ``path`` (n,), ``labels`` (n,), the monitors' arrays and ``acc`` are updated in place.

    Returns ``(steps_done, status)``: ``status`` is ``OK`` after ``n_steps`` whole steps, else
    ``REBUILD`` or ``FILTER`` for the step ``k0 + steps_done`` (see the module docstring).
    """
    n, dim = q.shape
    law = ip[I_LAW]
    implicit = ip[I_IMPLICIT] != 0
    has_target = ip[I_HAS_TARGET] != 0
    parallel = ip[I_PARALLEL] != 0
    skin = fp[F_SKIN]
    threshold = (0.5 * skin) ** 2
    navigation = ip[I_NAVIGATION] != 0
    damp_beta = implicit and law == LAW_OS and ip[I_OBSTACLE_TERM] != 0 and fp[F_C2B] != 0
    no_sum = np.zeros(0)  # beta_obstacles' w_out where its damping sum is not wanted
    q_r = np.zeros(dim)
    p_r = np.zeros(dim)
    # every agent's goal (n, dim): gamma_all's and FMOA's decision's
    goal_q = np.zeros((n, dim)) if law == LAW_FMOA or navigation else np.zeros((0, dim))
    goal_p = np.zeros((n, dim)) if navigation else np.zeros((0, dim))
    if has_target:
        for a in range(goal_p.shape[0]):
            for d in range(dim):
                goal_p[a, d] = target_v[d]
    for s in range(n_steps):
        k = k0 + s
        t = t0 + k * dt if k > 0 else t0
        # the Verlet lists' test (VerletCache.needs_rebuild)
        if skin == 0.0:
            for a in range(n):
                for d in range(dim):
                    if q[a, d] != q_ref[a, d]:
                        return s, REBUILD
        elif n > 0 and max_sq_displacement(q, q_ref) > threshold:
            return s, REBUILD
        # the monitors
        if ip[I_MONITOR_OBSTACLES] != 0:
            _obstacle_monitor(
                q, sa, sk, centers, radii, wall_points, wall_normals, fp[F_MONITOR_REACH], clear,
                inside,
            )  # fmt: skip
        if i.shape[0] > 0:
            ds2 = fp[F_D_SAFE] * fp[F_D_SAFE]
            if parallel:
                low, total = pair_minimum(q, start, nb, ds2)
            else:
                low, total = _pair_minimum(q, i, j, ds2)
            _collision_monitor(low, total, fp[F_R], acc)
        _motion_monitor(p, p_prev, dt, acc)
        if has_target:
            for d in range(dim):
                q_r[d] = target_q[d] + target_v[d] * t
                p_r[d] = target_v[d]
            for a in range(goal_q.shape[0]):
                for d in range(dim):
                    goal_q[a, d] = q_r[d]
        # the law's control
        u = np.zeros((n, dim))
        w_alpha = np.zeros(n)
        if parallel:
            alpha_and_damping(
                q, p, start, nb, fp[F_R], fp[F_EPS], fp[F_R_ALPHA], fp[F_D_ALPHA], fp[F_H_ALPHA],
                fp[F_A], fp[F_B], fp[F_C1A], fp[F_C2A], u, w_alpha,
            )  # fmt: skip
        else:
            alpha_pairs(
                q, p, i, j, fp[F_R], fp[F_EPS], fp[F_R_ALPHA], fp[F_D_ALPHA], fp[F_H_ALPHA],
                fp[F_A], fp[F_B], fp[F_C1A], fp[F_C2A], u,
            )  # fmt: skip
        beta_in_control = law == LAW_OS and ip[I_OBSTACLE_TERM] != 0
        beta_in_control = beta_in_control or (law == LAW_FMOA and ip[I_BETA_AFTER] == 0)
        has_obstacles = centers.shape[0] + wall_points.shape[0] > 0
        c2_beta = fp[F_C2B] if law == LAW_OS else 0.0
        # sum_k b_ik (n,) for the implicit damping of Olfati-Saber's beta term, else empty
        bd = np.zeros(n) if damp_beta and has_obstacles else no_sum
        if beta_in_control and has_obstacles:
            ub = np.zeros((n, dim))
            beta_obstacles(
                q, p, sa, sk, centers, radii, wall_points, wall_normals, fp[F_R_PRIME],
                fp[F_EPS], fp[F_D_BETA], fp[F_H_BETA], fp[F_C1B], c2_beta, ub, bd,
            )  # fmt: skip
            for a in range(n):
                for d in range(dim):
                    u[a, d] += ub[a, d]
        if navigation:
            ug = np.zeros((n, dim))
            gamma_all(q, p, goal_q, goal_p, fp[F_C1G], fp[F_C2G], ug)
            for a in range(n):
                for d in range(dim):
                    u[a, d] += ug[a, d]
        # the plant: implicit damping or explicit Euler
        w = np.zeros(n)
        if implicit:
            if parallel:
                w = w_alpha
            else:
                alpha_damping_pairs(
                    q, i, j, fp[F_R], fp[F_EPS], fp[F_R_ALPHA], fp[F_H_ALPHA], w
                )  # fmt: skip
            for a in range(n):
                w[a] = fp[F_C2A] * w[a]
            for a in range(bd.shape[0]):
                w[a] += fp[F_C2B] * bd[a]
            if navigation:
                for a in range(n):
                    w[a] += fp[F_C2G]
        p_next = np.empty((n, dim))
        for a in range(n):
            for d in range(dim):
                if implicit:
                    p_next[a, d] = (p[a, d] + u[a, d] * dt + w[a] * p[a, d] * dt) / (
                        1.0 + w[a] * dt
                    )
                else:
                    p_next[a, d] = p[a, d] + u[a, d] * dt
        # FMOA's rule, then its beta term after it
        if law == LAW_FMOA:
            p_next, case = _fmoa_redirect(
                q, p, p_next, i, j, start, nb, sa, sk, centers, radii, fp, ip, q_r, p_r, goal_q
            )
            for a in range(n):
                labels[a] = case[a]
            if ip[I_BETA_AFTER] != 0:
                after = np.zeros((n, dim))
                if has_obstacles:
                    beta_obstacles(
                        q, p, sa, sk, centers, radii, wall_points, wall_normals, fp[F_R_PRIME],
                        fp[F_EPS], fp[F_D_BETA], fp[F_H_BETA], fp[F_C1B], 0.0, after, no_sum,
                    )  # fmt: skip
                for a in range(n):
                    for d in range(dim):
                        if implicit:
                            p_next[a, d] = p_next[a, d] + after[a, d] * dt / (1.0 + w[a] * dt)
                        else:
                            p_next[a, d] = p_next[a, d] + after[a, d] * dt
        # actuator limits
        if fp[F_MAX_ACCEL] > 0:
            limit = fp[F_MAX_ACCEL] * dt
            for a in range(n):
                s2 = 0.0
                for d in range(dim):
                    s2 += (p_next[a, d] - p[a, d]) ** 2
                size = math.sqrt(s2)
                if size > limit:
                    f = limit / max(size, 1e-300)
                    for d in range(dim):
                        p_next[a, d] = p[a, d] + (p_next[a, d] - p[a, d]) * f
        if fp[F_MAX_SPEED] > 0:
            cap = fp[F_MAX_SPEED]
            for a in range(n):
                speed = row_norm(p_next, a)
                if speed > cap:
                    f = cap / max(speed, 1e-300)
                    for d in range(dim):
                        p_next[a, d] = p_next[a, d] * f
        # the safety layer: its screen here, the filter itself in Python when it may bind
        if ip[I_SAFETY] != 0:
            if _screen(
                q, p_next, i, j, start, nb, parallel, sa, sk, centers, radii, wall_points,
                wall_normals, dt, fp[F_D_SAFE_FILTER], fp[F_R], fp[F_SPHERE_REACH],
            ):  # fmt: skip
                done, p_f, corrected, frozen = _filter(
                    q, p_next, i, j, sa, sk, centers, radii, wall_points, wall_normals, dt, fp
                )
                if not done or not math.isfinite(max_speed(p_next)):
                    for a in range(n):
                        for d in range(dim):
                            p_next_out[a, d] = p_next[a, d]
                    return s, FILTER
                p_next = p_f
                acc[A_CORRECTED] += corrected
                acc[A_FROZEN] += frozen
            acc[A_FILTER_STEPS] += 1
        for a in range(n):
            sp = 0.0
            for d in range(dim):
                q[a, d] = q[a, d] + p_next[a, d] * dt
                p[a, d] = p_next[a, d]
                sp += p_next[a, d] * p_next[a, d]
            path[a] += math.sqrt(sp) * dt
    return n_steps, OK
