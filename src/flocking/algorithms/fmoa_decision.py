"""FMOA's decision (Sec. 3 of the FMOA paper, eqs. 5-9): which agents turn, and to where, as
plain numpy (the reference of the compiled kernel in
:mod:`flocking.algorithms.kernels.fmoa_kernel`). The law, the readings of the paper and the
case table are documented in :mod:`flocking.algorithms.fmoa`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.fmoa_cases import Case
from flocking.algorithms.fmoa_geometry import (
    DangerPairs,
    escape_nearest_first,
    first_per_agent,
    in_cone,
    perpendicular_unit,
)
from flocking.core.geometry import ray_hits_disc_after
from flocking.core.potentials import sigma_norm_of_length

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Redirect:
    """FMOA's decision for all agents at one step.

    Attributes
    ----------
    case : (n,) ndarray of int8
        :class:`Case` of each agent.
    turned : (n,) bool ndarray
        Agents whose velocity direction is replaced.
    direction : (n, dim) ndarray
        New unit direction where ``turned`` (undefined elsewhere).
    raw : (n, dim) ndarray, [m]
        The paper's vector ``v`` (a tangent vector ``d_t`` or ``q_gamma - q_i``) where ``turned``.
    """

    case: NDArray[np.int8]
    turned: NDArray[np.bool_]
    direction: FloatArray
    raw: FloatArray


def decide(
    q: FloatArray,
    p: FloatArray,
    formed: NDArray[np.bool_],
    pairs: DangerPairs,
    q_gamma: FloatArray | None,
    detect_range: float,
) -> Redirect:
    """Apply the cases of Sec. 3 to all agents at once.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
        Velocities to be judged (after the control update).
    formed : (n,) bool ndarray
        Flocking-formed status of each agent.
    pairs : DangerPairs
        Detected danger circles.
    q_gamma : (dim,) or (n, dim) ndarray, or None, [m]
        The destination: one for every agent, or each agent's own.
    detect_range : float, [m]
        ``r``: a danger circle is detected when ``d' <= r``.

    Returns
    -------
    Redirect
    """
    n, dim = q.shape
    case = np.zeros(n, dtype=np.int8)
    case[formed] = Case.FORMED
    turned = np.zeros(n, dtype=bool)
    direction = np.zeros((n, dim))
    raw = np.zeros((n, dim))
    if len(pairs.agent) == 0:
        return Redirect(case, turned, direction, raw)

    a = pairs.agent
    p_pair = p[a]
    p_in = in_cone(p_pair, pairs.unit, pairs.alpha)
    if q_gamma is not None:
        g_pair = np.broadcast_to(q_gamma, q.shape)[a] - q[a]
        g_norm = np.linalg.norm(g_pair, axis=1)
        g_in = in_cone(g_pair, pairs.unit, pairs.alpha)
        g_unit = g_pair / np.maximum(g_norm, 1e-300)[:, None]
        hit = ray_hits_disc_after(pairs.unit * pairs.rho[:, None], g_unit, pairs.danger_radius)
        g_front = g_in & (g_norm < hit)
        g_behind = g_in & ~g_front
    else:
        g_pair = np.zeros_like(p_pair)
        g_in = g_front = g_behind = np.zeros(len(a), dtype=bool)

    # the governing obstacle: the nearest danger circle that p points into
    gov = first_per_agent(a, pairs.gap, p_in, n)
    has = gov >= 0
    # (d): no cone contains p, the destination is behind a detected obstacle and p approaches it
    approaching = np.einsum("ij,ij->i", p_pair, pairs.unit) > 0
    gov_d = first_per_agent(a, pairs.gap, g_behind & approaching, n)
    use_d = ~has & (gov_d >= 0) & ~formed
    gov_all = np.where(has, gov, gov_d)

    idx = np.flatnonzero(has | use_d)
    g_idx = gov_all[idx]
    in_formed = formed[idx]
    ga = g_in[g_idx]
    gf = g_front[g_idx]
    # a target-free world has no destination tests: p in a cone turns to the tangent, as in (c)
    no_target = q_gamma is None
    sub_case = np.where(
        in_formed,
        Case.FORMED,
        np.where(
            ~has[idx],
            Case.D,
            np.where(no_target, Case.C, np.where(~ga, Case.A, np.where(gf, Case.B, Case.C))),
        ),
    ).astype(np.int8)
    case[idx] = sub_case

    e1 = pairs.unit[g_idx]
    alpha = pairs.alpha[g_idx]
    length = pairs.tangent_length[g_idx]
    # side of the turn: p's side of d_q, then the destination's, then counter-clockwise
    side = perpendicular_unit(e1, p[idx], g_pair[g_idx])
    tangent = np.cos(alpha)[:, None] * e1 + np.sin(alpha)[:, None] * side
    towards_goal = sub_case == Case.A
    new_dir = np.where(towards_goal[:, None], g_pair[g_idx], tangent)
    new_dir = new_dir / np.maximum(np.linalg.norm(new_dir, axis=1), 1e-300)[:, None]
    new_raw = np.where(towards_goal[:, None], g_pair[g_idx], tangent * length[:, None])
    moving = sub_case != Case.B
    moving &= ~(in_formed & ~has[idx])  # formed and not heading into a cone: follow neighbours

    rows = idx[moving]
    dirs = escape_nearest_first(new_dir[moving], e1[moving], rows, pairs, detect_range)
    turned[rows] = True
    direction[rows] = dirs
    raw[rows] = new_raw[moving]
    return Redirect(case, turned, direction, raw)


def apply_magnitude(
    p: FloatArray,
    redirect: Redirect,
    magnitude: str,
    eps: float,
    p_before: FloatArray | None = None,
    floor: FloatArray | None = None,
) -> FloatArray:
    """New velocities: turned agents get ``redirect.direction`` with the chosen magnitude.

    ``"euclidean"``: ``||p_i|| * direction``. ``"sigma"``: ``||p_i||_sigma v / ||v||_sigma``, with
    paper's vector ``v`` (its length), pointed along ``direction``. ``"work"``:
    ``min(||p_i||, ||b_i|| + max(0, (p_i - b_i) . direction))`` with ``b = p_before`` (the
    velocities before the step), but at least ``floor_i`` (a stalled agent's judged speed).
    """
    out = p.copy()
    t = redirect.turned
    speed = np.linalg.norm(p[t], axis=1)
    if magnitude == "work":
        before = np.zeros_like(p[t]) if p_before is None else p_before[t]
        along = np.einsum("ij,ij->i", p[t] - before, redirect.direction[t])
        speed = np.minimum(speed, np.linalg.norm(before, axis=1) + np.maximum(along, 0.0))
        if floor is not None:
            speed = np.maximum(speed, floor[t])
    elif magnitude == "sigma":
        v_len = np.linalg.norm(redirect.raw[t], axis=1)
        sig_v = sigma_norm_of_length(v_len, eps)
        speed = np.where(
            sig_v > 0, sigma_norm_of_length(speed, eps) * v_len / np.maximum(sig_v, 1e-300), speed
        )
    out[t] = speed[:, None] * redirect.direction[t]
    return out


__all__ = ["Redirect", "apply_magnitude", "decide"]
