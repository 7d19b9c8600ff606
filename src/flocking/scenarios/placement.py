"""Initial positions and velocities of the agents, drawn through an explicit Generator."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from flocking.scenarios.schema import AgentsSpec

FloatArray = NDArray[np.float64]


class PlacementError(ValueError):
    """The agents cannot be placed as asked."""


def place_agents(spec: AgentsSpec, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities for ``spec``.

    Returns
    -------
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
    """
    lo = np.asarray(spec.region[0], dtype=float)
    hi = np.asarray(spec.region[1], dtype=float)
    n, dim = spec.count, lo.shape[0]
    if spec.distribution == "grid":
        side = math.ceil(n ** (1.0 / dim) - 1e-9)
        axes = [lo[c] + (np.arange(side) + 0.5) * (hi[c] - lo[c]) / side for c in range(dim)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
        q = grid[:n].copy()
    else:
        q = _uniform_separated(n, lo, hi, spec.min_separation, rng)
    p = np.broadcast_to(np.asarray(spec.velocity, dtype=float), (n, dim)).copy()
    if spec.velocity_jitter > 0:
        p += rng.uniform(-spec.velocity_jitter, spec.velocity_jitter, size=(n, dim))
    return q, p


def _uniform_separated(
    n: int, lo: FloatArray, hi: FloatArray, min_sep: float, rng: np.random.Generator
) -> FloatArray:
    """Uniform points in the box, redrawing any closer than ``min_sep`` to an earlier one.

    Each round redraws, for every pair within ``min_sep``, its later point. Only redrawn points can
    be in a close pair in the next round (the others kept their places and none of their pairs was
    close), so after the first round the search runs on them alone: against a k-d tree of the
    points not redrawn so far, built once (a point redrawn later is masked out of it), and among
    all points ever redrawn. That gives the same
    rounds, and the same points for a given ``rng``, as searching all points in every round, in a
    time that scales to millions of agents.
    """
    dim = lo.shape[0]
    q = rng.uniform(lo, hi, size=(n, dim))
    if min_sep <= 0 or n < 2:
        return q
    pairs = cKDTree(q).query_pairs(min_sep, output_type="ndarray")
    if len(pairs) == 0:
        return q
    bad = np.unique(pairs.max(axis=1))
    fixed = np.ones(n, dtype=bool)  # not redrawn since fixed_tree was built
    fixed_idx = fixed_tree = moved = None
    for _ in range(199):
        if moved is None or len(moved) > max(4096, len(fixed_idx) // 8):
            # (re)index the points that stay put this round; the rest are searched directly
            fixed[:] = True
            fixed[bad] = False
            fixed_idx = np.flatnonzero(fixed)
            fixed_tree = cKDTree(q[fixed_idx])
            moved = bad
        q[bad] = rng.uniform(lo, hi, size=(len(bad), dim))
        vs_fixed = cKDTree(q[bad]).sparse_distance_matrix(
            fixed_tree, min_sep, output_type="ndarray"
        )
        vs_fixed = vs_fixed[fixed[fixed_idx[vs_fixed["j"]]]]
        among = cKDTree(q[moved]).query_pairs(min_sep, output_type="ndarray")
        late = np.concatenate(
            [
                np.maximum(bad[vs_fixed["i"]], fixed_idx[vs_fixed["j"]]),
                moved[among].max(axis=1) if len(among) else np.empty(0, dtype=np.intp),
            ]
        )
        if len(late) == 0:
            return q
        bad = np.unique(late)
        fixed[bad] = False
        moved = np.union1d(moved, bad)
    raise PlacementError(
        f"cannot place {n} agents {min_sep:g} m apart in the region; "
        "enlarge agents.region or lower agents.min_separation"
    )
