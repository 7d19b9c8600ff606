"""CAPT trajectories: synchronised arrival, limits, and the 2R separation guarantee."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.formation import FormationError, FormationSpec
from flocking.formation.assignment import optimal_assignment
from flocking.formation.capt import (
    arrival_time,
    capt_condition,
    min_separation_along,
    plan_capt,
    quintic,
)

R = 0.5
GAP = 2 * math.sqrt(2) * R


def separated(rng, n, half, dim, gap):
    """n points uniform in [-half, half]^dim, pairwise more than gap apart (rejection)."""
    pts = []
    while len(pts) < n:
        p = rng.uniform(-half, half, dim)
        if all(np.linalg.norm(p - q) > gap for q in pts):
            pts.append(p)
    return np.array(pts)


def random_case(rng, dim=2, half=3.0):
    return separated(rng, 6, half, dim, GAP), separated(rng, 6, half, dim, GAP)


def sampled_min_distance(plan, samples=2001):
    """Per-sample reference: smallest pairwise distance over a dense time grid."""
    pos, _, _ = plan.state(np.linspace(plan.t0, plan.arrival, samples))
    diff = pos[:, :, None, :] - pos[:, None, :, :]
    dist = np.linalg.norm(diff, axis=-1)
    n = pos.shape[1]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    return dist.min()


def test_quintic_is_rest_to_rest_with_the_stated_peaks():
    tau = np.linspace(0, 1, 100001)
    s, ds, dds = quintic(tau)
    assert (s[0], s[-1]) == (0.0, 1.0)
    assert ds[0] == ds[-1] == dds[0] == pytest.approx(0.0, abs=1e-12)
    assert dds[-1] == pytest.approx(0.0, abs=1e-12)
    assert ds.max() == pytest.approx(15 / 8, rel=1e-8)
    assert np.abs(dds).max() == pytest.approx(10 / math.sqrt(3), rel=1e-8)
    h = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=1e-6)
    assert np.all(np.diff(s) >= 0)


def test_plan_departs_together_arrives_together_within_limits():
    rng = np.random.default_rng(1)
    starts = rng.uniform([-5, -5, 0.5], [5, 5, 3.0], size=(6, 3))
    slots = FormationSpec().slots()
    plan = plan_capt(starts, slots, v_max=0.8, a_max=0.6, t0=2.0)
    assert plan.assignment.objective == "sumsq"
    t = np.linspace(0.0, plan.arrival + 3.0, 4001)
    pos, vel, acc = plan.state(t)
    assert pos.shape == vel.shape == acc.shape == (t.size, 6, 3)
    before, after = t <= plan.t0, t >= plan.arrival
    np.testing.assert_allclose(pos[before], np.broadcast_to(starts, pos[before].shape))
    np.testing.assert_allclose(
        pos[after], np.broadcast_to(plan.goals, pos[after].shape), atol=1e-12
    )
    assert np.all(vel[before | after] == 0) and np.all(acc[before | after] == 0)
    np.testing.assert_allclose(np.sort(plan.goals, axis=0), np.sort(slots, axis=0))
    speed = np.linalg.norm(vel, axis=-1)
    accel = np.linalg.norm(acc, axis=-1)
    assert speed.max() <= 0.8 * (1 + 1e-9) and accel.max() <= 0.6 * (1 + 1e-9)
    # One of the two limits is reached (to grid resolution) by the longest leg.
    assert max(speed.max() / 0.8, accel.max() / 0.6) > 0.999
    # Velocity and acceleration are the time derivatives of the position.
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(pos, dt, axis=0)[1:-1], vel[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(vel, dt, axis=0)[1:-1], acc[1:-1], atol=1e-3)
    # Straight lines: every position is on its start-goal segment.
    s, _, _ = quintic((t - plan.t0) / plan.duration)
    np.testing.assert_allclose(pos, starts + s[:, None, None] * (plan.goals - starts), atol=1e-12)


def test_state_at_a_scalar_time_and_a_vehicle_at_rest():
    slots = FormationSpec().slots()
    plan = plan_capt(slots, slots)
    assert plan.duration == 0.0
    pos, vel, acc = plan.state(1.0)
    assert pos.shape == (6, 3)
    np.testing.assert_array_equal(pos, slots)
    assert not vel.any() and not acc.any()


def test_arrival_time_formula_and_validation():
    assert arrival_time(10.0, 2.0, 100.0) == pytest.approx(15 / 8 * 10 / 2)
    assert arrival_time(10.0, 100.0, 2.0) == pytest.approx(math.sqrt(10 / math.sqrt(3) * 5))
    with pytest.raises(FormationError, match="^v_max: "):
        arrival_time(1.0, 0.0, 1.0)
    with pytest.raises(FormationError, match="^a_max: "):
        arrival_time(1.0, 1.0, float("nan"))


def test_exact_min_separation_matches_dense_sampling():
    rng = np.random.default_rng(2)
    for _ in range(20):
        starts, goals = random_case(rng, dim=3)
        plan = plan_capt(starts, goals, objective="sum")
        exact = plan.min_separation()
        sampled = sampled_min_distance(plan)
        assert exact <= sampled + 1e-12
        assert sampled - exact < 1e-3


def count_violations(objective, cases, seed, dim):
    rng = np.random.default_rng(seed)
    bad, worst = 0, np.inf
    for _ in range(cases):
        starts, goals = random_case(rng, dim=dim)
        assert capt_condition(starts, goals, R)
        r = optimal_assignment(starts, goals, objective)
        sep = min_separation_along(starts, r.goals(goals))
        bad += sep < 2 * R
        worst = min(worst, sep)
    return bad, worst


@pytest.mark.parametrize("dim", [2, 3])
def test_sumsq_never_violates_2R_and_the_plain_sum_does(dim):
    cases = 3000
    capt_bad, capt_worst = count_violations("sumsq", cases, seed=dim, dim=dim)
    sum_bad, sum_worst = count_violations("sum", cases, seed=dim, dim=dim)
    bottleneck_bad, _ = count_violations("bottleneck", cases, seed=dim, dim=dim)
    print(
        f"{dim}D, {cases} cases, R = {R} m: sumsq violations {capt_bad} (closest {capt_worst:.3f}"
        f" m), sum violations {sum_bad} (closest {sum_worst:.3f} m), bottleneck violations"
        f" {bottleneck_bad}, 2R = {2 * R} m"
    )
    assert capt_bad == 0 and capt_worst > 2 * R
    assert sum_bad > 0 and sum_worst < 2 * R


def test_a_plain_sum_collision_is_real_on_the_sampled_trajectories():
    rng = np.random.default_rng(4)
    for _ in range(500):
        starts, goals = random_case(rng)
        bad = plan_capt(starts, goals, objective="sum")
        if bad.min_separation() < 2 * R:
            break
    else:
        pytest.fail("no plain-sum violation found")
    assert sampled_min_distance(bad) < 2 * R
    good = plan_capt(starts, goals)
    assert sampled_min_distance(good) > 2 * R


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=100, deadline=None)
def test_capt_guarantee_property(seed):
    starts, goals = random_case(np.random.default_rng(seed), dim=3, half=2.0)
    assert plan_capt(starts, goals).min_separation() > 2 * R


def test_capt_condition_detects_close_pairs():
    pts = np.array([[0.0, 0.0], [GAP * 1.01, 0.0]])
    assert capt_condition(pts, pts + 5, R)
    assert not capt_condition(np.array([[0.0, 0.0], [GAP * 0.99, 0.0]]), pts, R)
