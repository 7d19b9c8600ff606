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
    """Uniform points in the box, redrawing any closer than ``min_sep`` to an earlier one."""
    q = rng.uniform(lo, hi, size=(n, lo.shape[0]))
    if min_sep <= 0 or n < 2:
        return q
    for _ in range(200):
        pairs = cKDTree(q).query_pairs(min_sep, output_type="ndarray")
        if len(pairs) == 0:
            return q
        bad = np.unique(pairs.max(axis=1))
        q[bad] = rng.uniform(lo, hi, size=(len(bad), lo.shape[0]))
    raise PlacementError(
        f"cannot place {n} agents {min_sep:g} m apart in the region; "
        "enlarge agents.region or lower agents.min_separation"
    )
