"""Separated uniform starts: they place whenever the density allows, and stay as before."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from flocking.scenarios.placement import (
    PlacementError,
    _densest_lattice,
    _front_growth,
    _uniform_separated,
    packing_bound,
    place_agents,
)
from flocking.scenarios.schema import AgentsSpec

SEP = 3.0


def box(side: float, dim: int) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(dim), np.full(dim, float(side))


def assert_placed(q: np.ndarray, n: int, lo: np.ndarray, hi: np.ndarray, sep: float) -> None:
    assert q.shape == (n, len(lo))
    assert np.all((q >= lo) & (q <= hi))
    if n > 1:
        nearest = cKDTree(q).query(q, k=2)[0][:, 1]
        assert nearest.min() >= sep


def plain_redraw(n, lo, hi, sep, rng):
    """The original sampler in its plain form: every round, redraw the later point of each
    close pair (all pairs searched by brute force); None after 200 checks."""
    q = rng.uniform(lo, hi, size=(n, len(lo)))
    for _ in range(200):
        i, j = np.triu_indices(n, 1)
        close = np.linalg.norm(q[i] - q[j], axis=1) <= sep
        if not close.any():
            return q
        bad = np.unique(j[close])
        q[bad] = rng.uniform(lo, hi, size=(len(bad), len(lo)))
    return None


@pytest.mark.parametrize(
    ("n", "side", "dim"),
    [(100, 40.0, 2), (80, 35.0, 2), (200, 60.0, 2), (300, 25.0, 3), (150, 20.0, 3)],
)
def test_issue_densities_place_on_every_seed(n, side, dim):
    lo, hi = box(side, dim)
    for seed in range(20):
        q = _uniform_separated(n, lo, hi, SEP, np.random.default_rng(seed))
        assert_placed(q, n, lo, hi, SEP)


def test_starts_the_old_sampler_placed_are_unchanged_and_its_failures_now_place():
    lo, hi = box(35.0, 2)
    kept = rescued = 0
    for seed in range(20):
        old = plain_redraw(80, lo, hi, SEP, np.random.default_rng(seed))
        new = _uniform_separated(80, lo, hi, SEP, np.random.default_rng(seed))
        if old is not None:
            np.testing.assert_array_equal(new, old)
            kept += 1
        else:
            assert_placed(new, 80, lo, hi, SEP)
            rescued += 1
    assert kept > 0 and rescued > 0  # both paths ran


def test_pairs_are_apart_by_brute_force():
    lo, hi = box(35.0, 2)
    for seed in range(5):
        q = _uniform_separated(80, lo, hi, SEP, np.random.default_rng(seed))
        assert pdist(q).min() >= SEP


@pytest.mark.parametrize(("n", "side", "dim"), [(80, 35.0, 2), (300, 25.0, 3), (200, 40.0, 2)])
def test_same_seed_same_points_other_seed_other_points(n, side, dim):
    lo, hi = box(side, dim)
    a = _uniform_separated(n, lo, hi, SEP, np.random.default_rng(7))
    b = _uniform_separated(n, lo, hi, SEP, np.random.default_rng(7))
    c = _uniform_separated(n, lo, hi, SEP, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(("n", "side", "dim"), [(200, 40.0, 2), (700, 25.0, 3)])
def test_beyond_random_packings_a_stretched_lattice_places(n, side, dim):
    lo, hi = box(side, dim)
    grown = len(_front_growth(lo, hi, SEP, 1.02, np.random.default_rng(0)))
    assert grown < n <= len(_densest_lattice(lo, hi, SEP))
    for seed in range(3):
        q = _uniform_separated(n, lo, hi, SEP, np.random.default_rng(seed))
        assert_placed(q, n, lo, hi, SEP)


def test_front_growth_fills_the_box_with_a_packing():
    lo, hi = np.zeros(2), np.array([60.0, 30.0])
    pts = _front_growth(lo, hi, SEP, 1.25, np.random.default_rng(3))
    assert_placed(pts, len(pts), lo, hi, SEP)
    # no large empty disc is left: every probe point is within 2 sep of the packing
    probe = np.random.default_rng(4).uniform(lo, hi, size=(2000, 2))
    assert cKDTree(pts).query(probe)[0].max() < 2 * SEP


@pytest.mark.parametrize(("n", "side", "dim"), [(500, 40.0, 2), (2000, 25.0, 3)])
def test_impossible_density_names_the_most_that_fit(n, side, dim):
    lo, hi = box(side, dim)
    with pytest.raises(PlacementError) as err:
        _uniform_separated(n, lo, hi, SEP, np.random.default_rng(0))
    msg = str(err.value)
    assert "\n" not in msg
    box_text = "x".join([f"[0,{side:g}]"] * dim)
    m = re.fullmatch(
        rf"cannot place {n} agents 3 m apart in {re.escape(box_text)}; "
        r"at most about (\d+) fit \(.*\)",
        msg,
    )
    assert m, msg
    most = int(m.group(1))
    assert len(_densest_lattice(lo, hi, SEP)) <= most <= packing_bound(lo, hi, SEP)
    # the count it names does place
    q = _uniform_separated(most, lo, hi, SEP, np.random.default_rng(1))
    assert_placed(q, most, lo, hi, SEP)


@given(
    sides=st.lists(st.floats(1.0, 30.0), min_size=2, max_size=3),
    sep=st.floats(0.5, 6.0),
    n=st.integers(2, 60),
    seed=st.integers(0, 2**32 - 1),
)
@settings(max_examples=40, deadline=None)
def test_places_validly_or_says_fewer_fit(sides, sep, n, seed):
    lo = np.zeros(len(sides))
    hi = np.asarray(sides)
    try:
        q = _uniform_separated(n, lo, hi, sep, np.random.default_rng(seed))
    except PlacementError as exc:
        most = int(re.search(r"at most about (\d+) fit", str(exc)).group(1))
        assert len(_densest_lattice(lo, hi, sep)) <= most < n
        assert most <= packing_bound(lo, hi, sep)
    else:
        assert_placed(q, n, lo, hi, sep)


def test_packing_bound_holds_for_the_lattices_and_a_known_packing():
    for sides in ([40.0, 40.0], [100.0, 7.0], [25.0, 25.0, 25.0], [60.0, 9.0, 4.0]):
        lo, hi = np.zeros(len(sides)), np.asarray(sides)
        assert len(_densest_lattice(lo, hi, SEP)) <= packing_bound(lo, hi, SEP)
    # 4 points fit in a square of side sep (its corners), 5 do not
    assert 4 <= packing_bound(np.zeros(2), np.full(2, SEP), SEP) < 5


def test_no_separation_is_one_plain_uniform_draw():
    lo, hi = box(1000.0, 2)
    q = _uniform_separated(10**6, lo, hi, 0.0, np.random.default_rng(11))
    np.testing.assert_array_equal(q, np.random.default_rng(11).uniform(lo, hi, size=(10**6, 2)))


def test_place_agents_draws_velocities_after_the_dense_positions():
    spec = AgentsSpec(
        count=80,
        region=((0.0, 0.0), (35.0, 35.0)),
        min_separation=SEP,
        velocity=(1.0, -0.5),
        velocity_jitter=0.2,
    )
    q1, p1 = place_agents(spec, np.random.default_rng(2))
    q2, p2 = place_agents(spec, np.random.default_rng(2))
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(p1, p2)
    assert_placed(q1, 80, np.zeros(2), np.full(2, 35.0), SEP)
    assert np.all(np.abs(p1 - np.array([1.0, -0.5])) <= 0.2)
