"""Initial positions and velocities of the agents, drawn through an explicit Generator."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from flocking.base.errors import FlockingError
from flocking.scenarios.schema import AgentsSpec

FloatArray = NDArray[np.float64]

# annulus outer radii (in units of the separation) of the front-growth tries, widest first:
# a wide annulus gives a more irregular packing, a thin one a denser one
_GROWTH_WIDTHS = (1.25, 1.02)
_GROWTH_CANDIDATES = 12  # candidates per active point and round of front growth


class PlacementError(FlockingError):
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
    """``n`` random points in the box ``[lo, hi]``, every pair at least ``min_sep`` apart.

    Tried in turn, each on the Generator's state the previous one left:

    1. :func:`_redraw_close`, the original sampler (so every start it placed stays the same);
    2. :func:`_sequential_fill`, random sequential addition up to the jamming density;
    3. :func:`_front_growth`, Poisson-disk growth of a packing that fills the box, each try
       denser than the last, of which ``n`` points are kept at random;
    4. the densest of a few lattices (:func:`_spread_lattice`), stretched to fill the box.

    Parameters
    ----------
    n : int
    lo, hi : (dim,) ndarray, [m]
        Corners of the box.
    min_sep : float, [m]
        0 gives plain uniform points.
    rng : numpy.random.Generator

    Returns
    -------
    q : (n, dim) ndarray, [m]

    Raises
    ------
    PlacementError
        If none of them places ``n`` points; the message gives the most that fit.
    """
    dim = lo.shape[0]
    if min_sep <= 0 or n < 2:
        return rng.uniform(lo, hi, size=(n, dim))
    # above this count no sampler can succeed, so the cheaper ones are not tried
    if n <= packing_bound(lo, hi, min_sep):
        q = _redraw_close(n, lo, hi, min_sep, rng)
        if q is not None:
            return q
        q = _sequential_fill(n, lo, hi, min_sep, rng)
        if q is not None:
            return q
    most = 0
    for width in _GROWTH_WIDTHS:
        pts = _front_growth(lo, hi, min_sep, width, rng)
        if len(pts) >= n:
            return pts[rng.choice(len(pts), n, replace=False)]
        most = max(most, len(pts))
    lattice = _spread_lattice(n, lo, hi, min_sep, rng)
    if lattice is not None:
        return lattice
    most = max(most, len(_densest_lattice(lo, hi, min_sep)))
    box = "x".join(f"[{a:g},{b:g}]" for a, b in zip(lo, hi, strict=True))
    raise PlacementError(
        f"cannot place {n} agents {min_sep:g} m apart in {box}; at most about {most} fit "
        "(enlarge agents.region or lower agents.min_separation)"
    )


def _redraw_close(
    n: int, lo: FloatArray, hi: FloatArray, min_sep: float, rng: np.random.Generator
) -> FloatArray | None:
    """Uniform points in the box, redrawing any closer than ``min_sep`` to an earlier one.

    Each round redraws, for every pair within ``min_sep``, its later point. Only redrawn points can
    be in a close pair in the next round (the others kept their places and none of their pairs was
    close), so after the first round the search runs on them alone: against a k-d tree of the
    points not redrawn so far, built once (a point redrawn later is masked out of it), and among
    all points ever redrawn. That gives the same
    rounds, and the same points for a given ``rng``, as searching all points in every round, in a
    time that scales to millions of agents.

    Returns None if close pairs remain after 199 rounds.
    """
    dim = lo.shape[0]
    q = rng.uniform(lo, hi, size=(n, dim))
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
    return None


class _CellGrid:
    """Points pairwise at least ``sep`` apart in a box, one per cell of side ``sep / sqrt(dim)``.

    A cell's diagonal is ``sep``, so no cell can hold two such points, and any point closer than
    ``sep`` to a query lies within ``floor(sqrt(dim)) + 1`` cells of the query's cell along each
    axis. The cell array is padded by that many empty cells on each side, so the neighbour look-up
    needs no bounds checks.
    """

    def __init__(self, lo: FloatArray, hi: FloatArray, sep: float) -> None:
        dim = lo.shape[0]
        self.lo, self.hi, self.sep = lo, hi, sep
        self.side = sep / math.sqrt(dim)
        reach = math.isqrt(dim) + 1
        self.inner = np.maximum(np.ceil((hi - lo) / self.side).astype(np.int64), 1)
        shape = self.inner + 2 * reach
        self.strides = np.cumprod(np.r_[shape[1:], 1][::-1])[::-1]
        self.pad = reach
        self.pos = np.full((int(np.prod(shape)), dim), np.inf)
        self.order: list[NDArray[np.int64]] = []  # filled cells, in the order they were filled
        offs = np.stack(
            np.meshgrid(*[np.arange(-reach, reach + 1)] * dim, indexing="ij"), axis=-1
        ).reshape(-1, dim)
        # nearest cells first: most rejected candidates are rejected by the first few
        offs = offs[np.argsort(np.sum(np.maximum(np.abs(offs) - 1, 0) ** 2, axis=1), kind="stable")]
        self.deltas = offs @ self.strides

    def cells(self, x: FloatArray) -> NDArray[np.int64]:
        """Flat cell index of each point ``x`` (k, dim) in the box."""
        idx = np.clip(np.floor((x - self.lo) / self.side).astype(np.int64), 0, self.inner - 1)
        return (idx + self.pad) @ self.strides

    def free(self, x: FloatArray) -> NDArray[np.bool_]:
        """Whether each point ``x`` (k, dim) is at least ``sep`` from every stored point."""
        alive = np.arange(len(x))  # not yet found near a stored point
        c, y = self.cells(x), x
        sep2 = self.sep**2
        for dlt in self.deltas:
            d = self.pos[c + dlt] - y
            keep = np.einsum("ij,ij->i", d, d) >= sep2
            if not keep.all():
                alive, c, y = alive[keep], c[keep], y[keep]
        ok = np.zeros(len(x), dtype=bool)
        ok[alive] = True
        return ok

    def add(self, x: FloatArray) -> None:
        """Store points ``x`` (k, dim), each free and at least ``sep`` from the others."""
        c = self.cells(x)
        self.pos[c] = x
        self.order.append(c)

    def points(self) -> FloatArray:
        """Stored points (m, dim) in the order they were added."""
        if not self.order:
            return np.empty((0, self.lo.shape[0]))
        return self.pos[np.concatenate(self.order)]


def _first_apart(x: FloatArray, sep: float) -> NDArray[np.bool_]:
    """Keep each point of ``x`` (k, dim) unless an earlier one is closer than ``sep``.

    The earlier point counts even if it is dropped itself (and so does one exactly ``sep`` away),
    so the kept points are pairwise more than ``sep`` apart, while fewer are kept than a
    one-by-one pass would keep.
    """
    keep = np.ones(len(x), dtype=bool)
    if len(x) > 1:
        pairs = cKDTree(x).query_pairs(sep, output_type="ndarray")
        keep[pairs.max(axis=1)] = False
    return keep


def _sequential_fill(
    n: int, lo: FloatArray, hi: FloatArray, sep: float, rng: np.random.Generator
) -> FloatArray | None:
    """Random sequential addition: uniform candidates, kept if free, until ``n`` are kept.

    Candidates come in batches; one is kept if it is ``sep`` from every point kept so far and
    from every earlier free candidate of its batch. Gives up (None) after about ``40 n``
    candidates, or sooner once the rate of the last batch could not reach ``n`` in them: near the
    jamming density (about 0.55 of the area covered by the discs of
    diameter ``sep`` in 2D, 0.38 in 3D).
    """
    dim = lo.shape[0]
    grid = _CellGrid(lo, hi, sep)
    have, drawn, budget = 0, 0, 40 * n + 10_000
    while have < n and drawn < budget:
        k = min(max(256, 2 * (n - have)), budget - drawn, 1 << 18)
        x = rng.uniform(lo, hi, size=(k, dim))
        drawn += k
        x = x[grid.free(x)]
        x = x[_first_apart(x, sep)][: n - have]
        grid.add(x)
        have += len(x)
        if have < n and len(x) * (budget - drawn) < (n - have) * k:
            return None  # even at this batch's (falling) rate the budget would run out
    return grid.points() if have == n else None


def _annulus(k: int, dim: int, inner: float, outer: float, rng: np.random.Generator) -> FloatArray:
    """``k`` points (k, dim) uniform in the shell ``inner <= |x| <= outer`` around the origin."""
    u = rng.uniform(size=k)
    r = (inner**dim + u * (outer**dim - inner**dim)) ** (1.0 / dim)
    v = rng.normal(size=(k, dim))
    return v * (r / np.linalg.norm(v, axis=1))[:, None]


def _front_growth(
    lo: FloatArray, hi: FloatArray, sep: float, width: float, rng: np.random.Generator
) -> FloatArray:
    """A packing at separation ``sep`` grown from one random point until it fills the box.

    Bridson's Poisson-disk growth, run on the whole front at once: each round, every active
    point draws candidates in the shell ``[sep, width * sep]`` around it; candidates inside the
    box and free of the packing are kept as by :func:`_first_apart` and become active; an active
    point none of whose candidates was free retires.

    Returns
    -------
    pts : (m, dim) ndarray, [m]
        All the points of the packing, in the order they were added.
    """
    dim = lo.shape[0]
    grid = _CellGrid(lo, hi, sep)
    first = rng.uniform(lo, hi, size=(1, dim))
    grid.add(first)
    active = first
    k = _GROWTH_CANDIDATES
    inner = sep * (1 + 1e-9)
    while len(active):
        x = np.repeat(active, k, axis=0) + _annulus(len(active) * k, dim, inner, width * sep, rng)
        ok = np.all((x >= lo) & (x <= hi), axis=1)
        ok[ok] = grid.free(x[ok])
        alive = ok.reshape(-1, k).any(axis=1)
        x = x[ok]
        x = x[_first_apart(x, sep)]
        grid.add(x)
        active = np.concatenate([active[alive], x])
    return grid.points()


def _lattices(dim: int) -> list[tuple[FloatArray, FloatArray]]:
    """Unit lattices as (cell sides (dim,), basis points (b, dim)), nearest neighbours 1 apart.

    Square/cubic, hexagonal with rows along each axis (2D), and face-centred cubic (3D).
    """
    out = [(np.ones(dim), np.zeros((1, dim)))]
    h = math.sqrt(3.0)
    if dim == 2:
        out.append((np.array([1.0, h]), np.array([[0.0, 0.0], [0.5, h / 2]])))
        out.append((np.array([h, 1.0]), np.array([[0.0, 0.0], [h / 2, 0.5]])))
    if dim == 3:
        a = math.sqrt(2.0)
        basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
        out.append((np.full(3, a), basis))
    return out


def _lattice_points(
    sides: FloatArray, basis: FloatArray, spacing: float, extent: FloatArray
) -> FloatArray:
    """Points of the lattice scaled by ``spacing``, from the origin, within ``[0, extent]``."""
    cells = np.floor(extent / (spacing * sides) + 1e-12).astype(np.int64) + 1
    axes = [np.arange(c) for c in cells]
    corner = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(sides))
    pts = ((corner[:, None, :] + basis[None] / sides) * sides * spacing).reshape(-1, len(sides))
    return pts[np.all(pts <= extent, axis=1)]


def _densest_lattice(lo: FloatArray, hi: FloatArray, sep: float) -> FloatArray:
    """The lattice of :func:`_lattices` with the most points ``sep`` apart in the box."""
    spacing = sep * (1 + 1e-9)
    fits = [_lattice_points(s, b, spacing, hi - lo) for s, b in _lattices(lo.shape[0])]
    return lo + max(fits, key=len)


def _spread_lattice(
    n: int, lo: FloatArray, hi: FloatArray, sep: float, rng: np.random.Generator
) -> FloatArray | None:
    """``n`` random points of a lattice stretched as far as it still fits ``n`` in the box.

    Of the lattices of :func:`_lattices` with at least ``n`` points at spacing ``sep``, the one
    with the most, stretched (by bisection on its spacing) as far as it still holds ``n`` points,
    shifted by a random part of the room it leaves; None if none holds ``n``.
    """
    extent = hi - lo
    spacing = sep * (1 + 1e-9)
    options = _lattices(lo.shape[0])
    counts = [len(_lattice_points(s, b, spacing, extent)) for s, b in options]
    best = int(np.argmax(counts))
    if counts[best] < n:
        return None
    sides, basis = options[best]
    a, b = spacing, spacing * (1 + float(np.max(extent)) / sep)
    for _ in range(60):
        mid = 0.5 * (a + b)
        if len(_lattice_points(sides, basis, mid, extent)) >= n:
            a = mid
        else:
            b = mid
    pts = _lattice_points(sides, basis, a, extent)
    pts = pts + rng.uniform(size=len(lo)) * (extent - pts.max(axis=0))
    return lo + pts[rng.choice(len(pts), n, replace=False)]


def packing_bound(lo: FloatArray, hi: FloatArray, sep: float) -> float:
    """An upper bound on how many points pairwise ``sep`` apart fit in the box.

    2D: Oler's inequality for a convex region of area ``A`` and perimeter ``P``,
    ``N <= 2 A / (sqrt(3) sep^2) + P / (2 sep) + 1``. 3D: the balls of diameter ``sep`` about
    the points are disjoint and lie in the box grown by ``sep / 2`` on every side, and fill at
    most ``pi / sqrt(18)`` of it (Kepler, for a large box) -- taken as 1 to stay a bound.
    """
    ext = hi - lo
    if lo.shape[0] == 2:
        return 2 * ext[0] * ext[1] / (math.sqrt(3) * sep**2) + (ext[0] + ext[1]) / sep + 1
    return float(np.prod(ext + sep)) / (math.pi / 6 * sep ** lo.shape[0])
