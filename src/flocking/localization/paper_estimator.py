"""The paper's subset-selection estimator (Section 5.2, Steps 1-5), vectorised over subsets.

Reading of the angle window
---------------------------
Step 4(a) computes the included angle ``a_ij`` at the unknown node between the rays to
reference nodes ``i`` and ``j`` with the law of cosines and keeps a 4-subset when all six
angles lie in ``[70.5 - phi, 70.5 + phi]`` degrees. At the centre of a regular tetrahedron
of reference nodes -- the best-conditioned 4-subset -- the law-of-cosines angle is
``arccos(-1/3) = 109.47`` degrees, never 70.5; ``70.53 = arccos(1/3)`` is its supplement.
Read literally, the window would keep subsets the unknown node sits *outside* of. This
module therefore compares the **supplement** ``180 - a_ij`` with
``[70.53 - phi, 70.53 + phi]`` (equivalently ``a_ij`` with ``[109.47 - phi, 109.47 + phi]``),
using the exact ``arccos(1/3)`` for the paper's rounded 70.5.

Step 4(b) is read as: for some choice of a "fourth" node, the three included angles
among the other three nodes lie in ``[60 - theta, 60 + theta]`` degrees (``a_ij`` itself,
no supplement: the unknown node is then the apex of a near-regular tetrahedron on those
three nodes), and the line from the unknown node to the fourth node makes an angle in
``[90 - omega, 90 + omega]`` degrees with the plane of the other three. A line-plane angle
is at most 90 degrees, so the window is effectively ``[90 - omega, 90]``. The fourth node
must also lie on the far side of the unknown node from that plane (the unknown node sits
between the triangle and the fourth node): on the near side all four rays fall in one
narrow cone and the subset's linear solve is ill-conditioned; allowing either side made the
estimator's RMSE in the 23-node room about three times worse (0.56 m instead of 0.18 m at
sigma = 0.1 m, 500 positions). The line-plane angle is not a function of the six included
angles alone (mirror ambiguity), so it is computed at the linear least-squares position
from all ranges that were heard; a badly shaped subset's own solution is too far off to
test it with (that reading gave errors of metres).

Each kept subset is solved exactly (``dim + 1`` nodes, ``dim`` differences of squared
ranges, a square linear system); the estimate is the mean ``H_avg`` of those positions.
When no subset passes, the best-conditioned subset is used and the result says
``fallback=True``: the one with the smallest noise gain ``|G|_F`` of its linear solve,
``G = d x / d L = M^-1 dRHS/dL`` (position error per metre of range noise). The geometric
dilution of precision is not used for this: four almost coplanar nodes have a fine GDOP
but an almost singular linear system.

2D: 3-subsets (triangles). At the centre of an equilateral triangle the included angles
are 120 degrees, supplement 60; test (a) compares the three supplements with
``[60 - phi, 60 + phi]``. Test (b) has no planar analogue and is not applied.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations
from math import comb

import numpy as np

from .errors import LocalizationError
from .geometry import prepare_ranges
from .least_squares import lls_solve
from .result import Estimate

__all__ = [
    "DEFAULT_OMEGA_DEG",
    "DEFAULT_PHI_DEG",
    "DEFAULT_THETA_DEG",
    "SUPPLEMENT_CENTRE_DEG",
    "SubsetEvaluation",
    "evaluate_subsets",
    "included_angle_cosines",
    "paper_estimate",
    "subset_indices",
]

#: Centre of the Step 4(a) window for the supplement 180 - a_ij [deg]: arccos(1/3) = 70.53
#: in 3D (regular tetrahedron, the paper's 70.5), 60 in 2D (equilateral triangle).
SUPPLEMENT_CENTRE_DEG = {3: float(np.degrees(np.arccos(1.0 / 3.0))), 2: 60.0}

#: Default half-widths of the windows [deg]: phi for test (a), theta and omega for test (b).
#: The paper gives no values. In the 23-node room (sigma = 0.1 m, 300 positions) phi = 20,
#: 25 and 30 give the same RMSE (0.18 m) with 88 %, 78 % and 56 % fallbacks; phi = 35 and
#: 40 keep worse-shaped subsets and raise it to 0.28 m and 0.44 m. 30 is the widest window
#: that costs nothing.
DEFAULT_PHI_DEG = 30.0
DEFAULT_THETA_DEG = 15.0
DEFAULT_OMEGA_DEG = 15.0

#: Subsets whose difference matrix has a Hadamard ratio |det M| / prod_k |M_k| below this
#: are treated as degenerate (nodes on one plane / line) and never used.
DEGENERATE_TOL = 1e-9


@lru_cache(maxsize=64)
def subset_indices(n: int, k: int) -> np.ndarray:
    """All k-subsets of ``range(n)`` in lexicographic order.

    Parameters
    ----------
    n, k : int

    Returns
    -------
    (C(n, k), k) ndarray of int
        Read-only (cached).
    """
    if n < k:
        return np.empty((0, k), dtype=np.intp)
    out = np.fromiter(
        (i for s in combinations(range(n), k) for i in s), dtype=np.intp, count=comb(n, k) * k
    ).reshape(-1, k)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=64)
def _pair_flat_index(n: int, k: int) -> np.ndarray:
    """(P, C(n, k)) flat indices ``i * n + j`` of each subset's node pairs (cached)."""
    S = subset_indices(n, k)
    p, q, _ = _pairs(k)
    out = np.ascontiguousarray((S[:, p] * n + S[:, q]).T)
    out.setflags(write=False)
    return out


def _all_rows(b: np.ndarray) -> np.ndarray:
    """Logical AND over the rows of a (P, K) boolean array."""
    out = b[0].copy()
    for row in b[1:]:
        out &= row
    return out


@lru_cache(maxsize=4)
def _pairs(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pair columns of a k-subset and, per member, the pair columns that do not contain it."""
    pairs = list(combinations(range(k), 2))
    p = np.array([a for a, _ in pairs], dtype=np.intp)
    q = np.array([b for _, b in pairs], dtype=np.intp)
    without = np.array(
        [[c for c, (a, b) in enumerate(pairs) if m not in (a, b)] for m in range(k)],
        dtype=np.intp,
    )
    return p, q, without


def included_angle_cosines(anchors: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Cosines of the included angles at the unknown node for every pair of nodes.

    Parameters
    ----------
    anchors : (n, dim) ndarray, [m]
    ranges : (n,) ndarray, [m]

    Returns
    -------
    (n, n) ndarray, [-]
        ``C[i, j] = cos a_ij``; may leave [-1, 1] when noisy ranges are inconsistent with
        a triangle, and is NaN/inf for a zero range. The diagonal is 1.
    """
    # Step 1: L_ij = |a_i - a_j| between reference nodes.
    d2 = np.sum((anchors[:, None, :] - anchors[None, :, :]) ** 2, axis=-1)
    r2 = ranges * ranges
    # Step 4(a): cos a_ij = (L_i^2 + L_j^2 - L_ij^2) / (2 L_i L_j)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = (r2[:, None] + r2[None, :] - d2) / (2.0 * np.outer(ranges, ranges))
    np.fill_diagonal(c, 1.0)
    return c


def _cos_window(lo_deg: float, hi_deg: float) -> tuple[float, float]:
    """[cos(hi), cos(lo)] for an angle window clipped to [0, 180] degrees."""
    lo = np.radians(min(max(lo_deg, 0.0), 180.0))
    hi = np.radians(min(max(hi_deg, 0.0), 180.0))
    return float(np.cos(hi)), float(np.cos(lo))


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Column-wise dot product of (dim, K) arrays (explicit sum: faster than np.sum here)."""
    out = u[0] * v[0]
    for i in range(1, u.shape[0]):
        out += u[i] * v[i]
    return out


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product of (3, K) arrays of column vectors."""
    return np.stack(
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    )


def _solve_subsets(
    anchors: np.ndarray, ranges: np.ndarray, subsets: np.ndarray, *, gain: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Exact position of each (dim + 1)-subset from dim differences of squared ranges.

    Vectors are held as (dim, K) arrays so every operation runs over all K subsets.

    Parameters
    ----------
    anchors : (n, dim) ndarray, [m]
    ranges : (n,) ndarray, [m]
    subsets : (K, dim + 1) ndarray of int
        Indices into ``anchors``.
    gain : bool
        Also return each subset's noise gain.

    Returns
    -------
    positions : (K, dim) ndarray, [m]
        NaN for degenerate subsets.
    ok : (K,) ndarray of bool
        False for degenerate subsets (Hadamard ratio below ``DEGENERATE_TOL``).
    noise_gain : (K,) ndarray, [m/m] or None
        ``|G|_F`` with ``G = d x / d L`` (inf for degenerate subsets).
    """
    dim = anchors.shape[1]
    at = anchors.T
    cols = np.ascontiguousarray(subsets.T)
    P = [np.take(at, c, axis=1) for c in cols]  # (dim, K) each
    L2 = [np.take(ranges, c) ** 2 for c in cols]  # (K,) each
    p2 = [_dot(v, v) for v in P]
    # Row k of M: m_k = 2 (a_k - a_0);  rhs_k = (|a_k|^2 - |a_0|^2) - (L_k^2 - L_0^2)
    m = [2.0 * (P[k] - P[0]) for k in range(1, dim + 1)]
    rhs = [(p2[k] - p2[0]) - (L2[k] - L2[0]) for k in range(1, dim + 1)]
    if dim == 3:
        # M^-1 = [m1 x m2, m2 x m0, m0 x m1] / det,  det = m0 . (m1 x m2)
        adj = [_cross(m[1], m[2]), _cross(m[2], m[0]), _cross(m[0], m[1])]
    else:
        # [[a, b], [c, d]]^-1 = [[d, -b], [-c, a]] / (a d - b c)
        adj = [np.stack([m[1][1], -m[1][0]]), np.stack([-m[0][1], m[0][0]])]
    det = _dot(m[0], adj[0])
    # Hadamard ratio |det M| / prod_k |m_k| in [0, 1]: 0 = flat subset.
    rows = np.sqrt(_dot(m[0], m[0]))
    for v in m[1:]:
        rows = rows * np.sqrt(_dot(v, v))
    ok = np.abs(det) > DEGENERATE_TOL * rows
    for b in rhs:
        ok &= np.isfinite(b)
    inv_det = 1.0 / np.where(ok, det, 1.0)
    x = sum(c * b for c, b in zip(adj, rhs, strict=True)) * inv_det
    x[:, ~ok] = np.nan
    g = None
    if gain:
        # d rhs_k / d L_0 = 2 L_0, d rhs_k / d L_k = -2 L_k;  G = M^-1 (d rhs / d L):
        # |G|_F^2 = 4 L_0^2 |sum_k C_k|^2 + 4 sum_k L_k^2 |C_k|^2,  C_k = adj_k / det
        c_sum = sum(adj)
        g2 = L2[0] * _dot(c_sum, c_sum)
        for k in range(dim):
            g2 = g2 + L2[k + 1] * _dot(adj[k], adj[k])
        g = np.where(ok, 2.0 * np.sqrt(g2) * np.abs(inv_det), np.inf)
    return x.T, ok, g


@dataclass(frozen=True)
class SubsetEvaluation:
    """Outcome of Step 4 for every subset of the nodes that heard the unknown node.

    Attributes
    ----------
    subsets : (K, dim + 1) ndarray of int
        Candidate subsets, indices into the evaluated ``anchors``; ``K = C(n, dim + 1)``.
    cos : (K, P) ndarray, [-]
        Included-angle cosines per subset, pairs in lexicographic order ((0,1), (0,2), ...);
        ``P = 6`` in 3D, 3 in 2D.
    pass_a : (K,) ndarray of bool
        Step 4(a): all supplements ``180 - a_ij`` in ``[c - phi, c + phi]``.
    pass_b : (K,) ndarray of bool
        Step 4(b) and not 4(a) (always False in 2D).
    positions : (K, dim) ndarray, [m]
        Subset position estimates; NaN where not computed (subsets failing both tests,
        unless ``solve_all``) or degenerate.
    solvable : (K,) ndarray of bool
        Subset was solved and is not degenerate.
    noise_gain : (K,) ndarray, [m/m]
        ``|d x / d L|_F`` of each solved subset's linear solve; inf where not solved.
    """

    subsets: np.ndarray
    cos: np.ndarray
    pass_a: np.ndarray
    pass_b: np.ndarray
    positions: np.ndarray
    solvable: np.ndarray
    noise_gain: np.ndarray

    @property
    def kept(self) -> np.ndarray:
        """(K,) bool: the set H, subsets that passed (a) or (b) and are not degenerate."""
        return (self.pass_a | self.pass_b) & self.solvable


def evaluate_subsets(
    anchors: np.ndarray,
    ranges: np.ndarray,
    *,
    phi_deg: float = DEFAULT_PHI_DEG,
    theta_deg: float = DEFAULT_THETA_DEG,
    omega_deg: float = DEFAULT_OMEGA_DEG,
    solve_all: bool = False,
    x_ref: np.ndarray | None = None,
) -> SubsetEvaluation:
    """Apply the Step 4 tests to every (dim + 1)-subset at once (no per-subset loop).

    Parameters
    ----------
    anchors : (n, dim) ndarray, [m]
        Reference nodes that heard the unknown node (validated, no NaN ranges).
    ranges : (n,) ndarray, [m]
        Their ranges.
    phi_deg, theta_deg, omega_deg : float, [deg]
        Window half-widths of tests (a), (b)(1) and (b)(2).
    solve_all : bool
        Also solve the subsets that fail both tests (needed for the fallback).
    x_ref : (dim,) ndarray, [m], optional
        Where the unknown node is taken to be for the line-plane angle of test (b)(2);
        default the linear least-squares position from all ``n`` ranges.

    Returns
    -------
    SubsetEvaluation
    """
    n, dim = anchors.shape
    k = dim + 1
    S = subset_indices(n, k)
    _, _, without = _pairs(k)
    C = included_angle_cosines(anchors, ranges)
    cos_t = np.take(C, _pair_flat_index(n, k))  # (P, K); rows are pairs
    # The cosine windows lie inside [-1, 1], so inconsistent (|cos| > 1) or NaN values fail.

    # Step 4(a): 180 - a_ij in [c - phi, c + phi]  <=>  a_ij in [180 - c - phi, 180 - c + phi]
    centre = 180.0 - SUPPLEMENT_CENTRE_DEG[dim]
    lo, hi = _cos_window(centre - phi_deg, centre + phi_deg)
    pass_a = _all_rows((cos_t >= lo) & (cos_t <= hi))

    K = S.shape[0]
    pass_b = np.zeros(K, dtype=bool)
    if dim == 3:
        # Step 4(b)(1): a_ij in [60 - theta, 60 + theta] for the three pairs without node m.
        lo60, hi60 = _cos_window(60.0 - theta_deg, 60.0 + theta_deg)
        w60 = (cos_t >= lo60) & (cos_t <= hi60)
        tri_ok = np.stack([_all_rows(w60[cols]) for cols in without], axis=1)  # (K, 4)
        cand_b = (tri_ok[:, 0] | tri_ok[:, 1] | tri_ok[:, 2] | tri_ok[:, 3]) & ~pass_a
    else:
        cand_b = np.zeros(K, dtype=bool)

    need = np.ones(K, dtype=bool) if solve_all else (pass_a | cand_b)
    positions = np.full((K, dim), np.nan)
    solvable = np.zeros(K, dtype=bool)
    noise_gain = np.full(K, np.inf)
    rows = np.flatnonzero(need)
    if rows.size:
        x, ok, g = _solve_subsets(anchors, ranges, S[rows], gain=True)
        positions[rows] = x
        solvable[rows] = ok
        noise_gain[rows] = g

    if dim == 3:
        rows_b = np.flatnonzero(cand_b & solvable)
        if rows_b.size:
            x_ref = lls_solve(anchors, ranges) if x_ref is None else x_ref
            A = anchors[S[rows_b]]  # (R, 4, 3)
            others = np.array([[j for j in range(4) if j != m] for m in range(4)])
            tri = A[:, others, :]  # (R, 4, 3, 3): for fourth node m, the other three
            e1 = (tri[:, :, 1] - tri[:, :, 0]).reshape(-1, 3).T
            e2 = (tri[:, :, 2] - tri[:, :, 0]).reshape(-1, 3).T
            nrm = _cross(e1, e2).T.reshape(-1, 4, 3)  # normal of the plane without node m
            v = A - x_ref  # (R, 4, 3): ray from the unknown node to the fourth node
            # Step 4(b)(2): line-plane angle beta, sin beta = |n . v| / (|n| |v|);
            # beta in [90 - omega, 90]  <=>  sin beta >= cos omega
            nv = np.sum(nrm * v, axis=-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                sin_beta = np.abs(nv) / (np.linalg.norm(nrm, axis=-1) * np.linalg.norm(v, axis=-1))
            # Fourth node on the far side: n . (a_4 - x) and n . (a_1 - x) differ in sign.
            far_side = nv * np.sum(nrm * (tri[:, :, 0] - x_ref), axis=-1) < 0
            plane_ok = far_side & (sin_beta >= np.cos(np.radians(min(max(omega_deg, 0.0), 90.0))))
            pass_b[rows_b] = np.any(tri_ok[rows_b] & plane_ok, axis=1)

    cos = cos_t.T
    for arr in (cos, pass_a, pass_b, positions, solvable, noise_gain):
        arr.setflags(write=False)
    return SubsetEvaluation(
        subsets=S,
        cos=cos,
        pass_a=pass_a,
        pass_b=pass_b,
        positions=positions,
        solvable=solvable,
        noise_gain=noise_gain,
    )


def paper_estimate(
    anchors: np.ndarray,
    ranges: np.ndarray,
    *,
    phi_deg: float = DEFAULT_PHI_DEG,
    theta_deg: float = DEFAULT_THETA_DEG,
    omega_deg: float = DEFAULT_OMEGA_DEG,
    nan_policy: str = "omit",
) -> Estimate:
    """The paper's estimator: mean of the positions of the well-shaped node subsets.

    Step 4 runs over all ``C(n, dim + 1)`` subsets of the ``n`` nodes that heard the
    unknown node (C(23, 4) = 8,855 in the paper's room) as array operations; see the module
    docstring for how the angle windows are read (the supplement of the law-of-cosines
    angle is compared with 70.53 +- phi degrees).

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions, ``dim`` in {2, 3}.
    ranges : (m,) array_like, [m]
        Measured ranges; NaN = dropped packet.
    phi_deg : float, [deg]
        Half-width of the Step 4(a) window.
    theta_deg, omega_deg : float, [deg]
        Half-widths of the Step 4(b) windows (3D only).
    nan_policy : {"omit", "raise"}
        What to do with NaN ranges.

    Returns
    -------
    Estimate
        ``method="paper"``; ``n_subsets``, ``n_kept``, ``n_kept_b`` and ``subsets`` describe
        the set H. ``fallback=True`` when H was empty and the best-conditioned subset was used.

    Raises
    ------
    LocalizationError
        Fewer than ``dim + 1`` usable ranges, or the nodes that heard the unknown node are
        coincident / collinear (2D) / coplanar (3D), or a negative window half-width.
    """
    for name, val in (("phi", phi_deg), ("theta", theta_deg), ("omega", omega_deg)):
        if not (np.isfinite(val) and val >= 0):
            raise LocalizationError(f"{name} must be a finite angle >= 0 degrees, got {val}")
    pr = prepare_ranges(anchors, ranges, nan_policy=nan_policy)
    x_ref = lls_solve(pr.anchors, pr.ranges)
    angles = {"phi_deg": phi_deg, "theta_deg": theta_deg, "omega_deg": omega_deg}
    ev = evaluate_subsets(pr.anchors, pr.ranges, x_ref=x_ref, **angles)
    kept = ev.kept
    n_kept = int(kept.sum())
    if n_kept:
        # Step 5: H_avg = mean of the positions in H.
        pos = ev.positions[kept].mean(axis=0)
        return Estimate(
            position=pos,
            method="paper",
            used=pr.used,
            n_subsets=int(ev.subsets.shape[0]),
            n_kept=n_kept,
            n_kept_b=int((kept & ev.pass_b).sum()),
            subsets=pr.used[ev.subsets[kept]],
        )
    # Fallback: solve every subset and take the one with the smallest noise gain.
    x_all, _, g = _solve_subsets(pr.anchors, pr.ranges, ev.subsets, gain=True)
    best = int(np.argmin(g))
    if not np.isfinite(g[best]):
        raise LocalizationError("every reference-node subset is degenerate")
    return Estimate(
        position=x_all[best],
        method="paper",
        used=pr.used,
        n_subsets=int(ev.subsets.shape[0]),
        n_kept=0,
        fallback=True,
        subsets=pr.used[ev.subsets[best]][None, :],
        message=(
            "no subset passed the angle tests; used the best-conditioned subset "
            f"(noise gain {g[best]:.3g} m/m)"
        ),
    )
