"""A vehicle lost mid-transit: the remaining vehicles' new slots, the lost vehicle's growing
sphere as an obstacle, and the three policies flown by simulated quadrotors."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.formation.assignment import assign
from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.errors import FormationError
from flocking.formation.link_loss import (
    LostSpheres,
    possible_travel,
    remaining_slots,
    slot_clearance,
)
from flocking.formation.metrics import formation_rms_series, lost_sphere_clearance
from flocking.formation.mission import MissionPlan
from flocking.formation.run import run_formation
from flocking.formation.scenario import formation_from_dict
from flocking.formation.slots import FormationSpec, row_layers
from flocking.scenarios.schema import ScenarioError

SLOTS = FormationSpec(count=6).slots()
LAYERS = row_layers(6)


def lose(policy: str, vehicle: int = 2, at: float = 3.0, seed: int = 0, extra=()):
    return run_formation(
        load_formation(
            "formation-same-height",
            [
                f"faults.on_loss={policy}",
                f"faults.lose=[{{vehicle = {vehicle}, at = {at}}}]",
                "simulation.duration=12",
                *extra,
            ],
            seed,
        )
    )


# ---------------------------------------------------------------- the sphere's growth rule
def test_possible_travel_is_the_reach_of_a_limited_double_integrator():
    # from rest: a t^2 / 2 until max speed (t1 = 1 s at 2 m/s, 2 m/s^2), then v t
    d = possible_travel(np.array([0.0, 0.5, 1.0, 3.0]), np.zeros(4), 2.0, 2.0, np.inf)
    np.testing.assert_allclose(d, [0.0, 0.25, 1.0, 1.0 + 2.0 * 2.0])
    # faster than max_speed when last seen: that speed bounds it
    np.testing.assert_allclose(possible_travel(np.array([2.0]), np.array([3.0]), 2.0, 2.0, 9), 6)
    # the cap, and a vehicle never seen
    np.testing.assert_allclose(
        possible_travel(np.array([10.0, np.inf]), np.ones(2), 2, 2, 1.5), 1.5
    )


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.0, 3.0), st.floats(0.1, 3.0), st.floats(0.5, 5.0), st.floats(0.0, 10.0),
    st.integers(0, 2**31),
)  # fmt: skip
def test_no_limited_trajectory_leaves_the_bound(speed, vmax, amax, horizon, seed):
    """Brute force: random bang-bang accelerations within the limits never get farther than
    D(t) from the start."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    v = rng.normal(size=3)
    v *= speed / max(np.linalg.norm(v), 1e-12)
    x = np.zeros(3)
    cap_speed = max(vmax, speed)
    steps = int(horizon / dt)
    for k in range(steps):
        a = rng.normal(size=3)
        v = v + amax * dt * a / np.linalg.norm(a)
        s = np.linalg.norm(v)
        if s > cap_speed:
            v *= cap_speed / s
        x = x + v * dt
        t = (k + 1) * dt
        assert np.linalg.norm(x) <= possible_travel(t, speed, vmax, amax, np.inf) + 2 * amax * dt
    assert possible_travel(horizon, speed, vmax, amax, 0.7) <= 0.7


# ---------------------------------------------------------------- re-assignment
def test_five_of_six_keep_the_front_layers_filled():
    rng = np.random.default_rng(1)
    q = SLOTS[[0, 1, 2, 3, 5]] + rng.normal(0, 0.3, (5, 3))  # the vehicle of slot 4 is gone
    slot_of, a = remaining_slots(q, SLOTS, LAYERS, "paper")
    assert {0, 1, 2} <= set(slot_of)  # the front and second layers full
    assert sorted(slot_of) == [0, 1, 2, 3, 5]  # near their own slots: nobody moves over
    assert len(set(slot_of)) == 5


@pytest.mark.parametrize("rule", ["paper", "sum", "sumsq", "bottleneck"])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
def test_the_partial_layer_is_the_rule_s_best_choice(rule, m):
    """Brute force over every m-slot subset that fills the front layers: the chosen one has
    the least objective value."""
    rng = np.random.default_rng(m)
    q = rng.uniform([0, 0, 1], [9, 8, 3], (m, 3))
    slot_of, a = remaining_slots(q, SLOTS, LAYERS, rule)
    assert len(set(slot_of)) == m
    full = int(np.searchsorted(np.cumsum(np.bincount(LAYERS)), m, side="right"))
    must = list(np.flatnonzero(full > LAYERS))
    rest = list(np.flatnonzero(full == LAYERS))
    assert set(must) <= set(slot_of)
    values = []
    for extra in itertools.combinations(rest, m - len(must)):
        cols = np.array(must + list(extra))
        sub_layers = np.unique(LAYERS[cols], return_inverse=True)[1]
        r = rule if rule != "paper" or (sub_layers == 0).sum() == 1 else "sum"
        values.append(assign(q, SLOTS[cols], r, sub_layers if r == "paper" else None).value)
    assert a.value <= min(values) + 1e-9
    assert len(set(slot_of.tolist())) == m  # m distinct slots


def test_slots_a_lost_sphere_covers_are_left_out_while_others_remain():
    centre = SLOTS[0] + [0.1, 0.0, 0.0]  # the front vehicle lost at its slot
    spheres = LostSpheres(np.array([0]), centre[None, :], np.array([0.3]), np.array([1.4]))
    clear = slot_clearance(SLOTS, spheres, 0.5)
    assert clear[0] < 0 and (clear[1:] > 0).all()
    q = SLOTS[1:] + 0.1
    slot_of, _ = remaining_slots(q, SLOTS, LAYERS, "paper", clear)
    assert 0 not in slot_of and sorted(slot_of) == [1, 2, 3, 4, 5]
    # too few free slots: the least covered one makes up the number
    clear2 = clear.copy()
    clear2[[1, 2]] = [-0.1, -2.0]
    slot_of, _ = remaining_slots(q, SLOTS, LAYERS, "paper", clear2)
    assert sorted(slot_of) == [0, 1, 3, 4, 5]


def test_on_loss_is_checked_everywhere_it_is_read():
    with pytest.raises(FormationError, match="on_loss"):
        MissionPlan(SLOTS, LAYERS, on_loss="scatter")
    with pytest.raises(ScenarioError, match="faults.on_loss"):
        formation_from_dict({"faults": {"on_loss": "scatter"}}, "t")
    with pytest.raises(ScenarioError, match=r"faults.lose\[0\].vehicle"):
        formation_from_dict({"faults": {"lose": [{"vehicle": 6, "at": 1.0}]}}, "t")
    with pytest.raises(ScenarioError, match="lost twice"):
        formation_from_dict(
            {"faults": {"lose": [{"vehicle": 1, "at": 1.0}, {"vehicle": 1, "at": 2.0}]}}, "t"
        )
    with pytest.raises(ScenarioError, match=r"faults.lose\[0\].at"):
        formation_from_dict({"faults": {"lose": [{"vehicle": 1, "at": -1.0}]}}, "t")
    s = formation_from_dict(
        {"faults": {"on_loss": "reassign", "lose": [{"vehicle": 1, "at": 2}]}}, "t"
    )
    again = formation_from_dict(s.to_dict(), "t")
    assert again == s


# ---------------------------------------------------------------- flights
def _others_outside(r, vehicle):
    tr, log = r.trajectory, r.log
    c = lost_sphere_clearance(tr.t, tr.q, log.t, log.q, log.lost_radius)[:, :, vehicle]
    return np.nanmin(c)


def test_reassign_the_remaining_five_form_the_new_slots_clear_of_the_lost_one():
    r = lose("reassign", vehicle=2, at=1.0)
    m, log = r.metrics, r.log
    assert m["lost"] == [2] and m["lost_at"] == [1.0] and m["reassigned_at"] == [1.0]
    ra = log.reassignments[0]
    assert list(ra.vehicles) == [0, 1, 3, 4, 5] and len(set(ra.slots)) == 5
    # the remaining five reach the re-assigned slots (the truth, not the mission's view)
    tr = r.trajectory
    rms = formation_rms_series(tr.q[:, ra.vehicles], r.plan.slots[ra.slots])
    assert rms[-1] < r.plan.tolerance and m["time_to_reformation"] is not None
    assert m["formation_rms_final"] < r.plan.tolerance
    assert np.isnan(log.goals[2]).all()
    assert m["collision_steps"] == 0
    assert m["lost_sphere_inside_steps"] == 0 and m["lost_sphere_min_clearance"] > 0
    assert _others_outside(r, 2) > 0
    # the sphere grew from the body radius to its cap: braking from its last speed + leash
    radii = log.lost_radius[:, 2]
    radii = radii[np.isfinite(radii)]
    assert radii[0] == pytest.approx(r.plan.lost_radius, abs=1e-9)
    k = np.searchsorted(tr.t, 1.0 - 1e-9)
    s0 = np.linalg.norm(tr.p[k, 2])
    cap = s0**2 / (2 * r.plan.max_accel) + r.plan.leash
    assert s0 > 0.3 and radii[-1] == pytest.approx(r.plan.lost_radius + cap)
    # the lost vehicle heard nothing after the loss: it braked to its last target, in its sphere
    assert np.linalg.norm(tr.q[k:, 2] - tr.q[k, 2], axis=1).max() < cap
    assert not tr.channels["ok"][-1, 2] and tr.channels["ok"][-1, [0, 1, 3, 4, 5]].all()


def test_two_losses_reassign_twice():
    r = run_formation(
        load_formation(
            "formation-same-height",
            [
                "faults.on_loss=reassign",
                "faults.lose=[{vehicle = 2, at = 2.0}, {vehicle = 4, at = 4.0}]",
                "simulation.duration=20",
            ],
        )
    )
    m = r.metrics
    assert m["lost"] == [2, 4] and m["reassigned_at"] == [2.0, 4.0]
    assert list(r.log.reassignments[-1].vehicles) == [0, 1, 3, 5]
    assert m["formation_rms_final"] < r.plan.tolerance
    assert m["collision_steps"] == 0 and m["lost_sphere_inside_steps"] == 0


def test_hold_keeps_the_others_where_they_were_and_out_of_the_sphere():
    r = lose("hold", vehicle=2, at=3.0)
    m, tr = r.metrics, r.trajectory
    assert m["lost"] == [2] and m["reassigned_at"] == [] and m["time_to_reformation"] is None
    k = np.searchsorted(tr.t, 3.0)
    others = [0, 1, 3, 4, 5]
    moved = np.linalg.norm(tr.q[-1, others] - tr.q[k, others], axis=1)
    assert moved.max() < 0.5  # braked from transit speed and held
    assert m["lost_sphere_inside_steps"] == 0 and _others_outside(r, 2) > 0
    assert m["collision_steps"] == 0


def test_hold_a_vehicle_the_growing_sphere_reaches_gives_way_to_its_edge():
    """With a 3 m cap the sphere grows over two holding vehicles' places: they are pushed out
    ahead of it (the guidance sees it sphere_lead later) and hold at its edge."""
    r = lose("hold", vehicle=2, at=3.0, extra=["guidance.lost_travel_cap=3.0"])
    tr, log = r.trajectory, r.log
    k = np.searchsorted(tr.t, 3.0)
    centre, final_radius = log.q[-1, 2], log.lost_radius[-1, 2]
    was_inside = np.linalg.norm(tr.q[k] - centre, axis=1) < final_radius
    was_inside[2] = False
    assert was_inside.sum() >= 1  # the case this test is about
    assert r.metrics["lost_sphere_inside_steps"] == 0
    gap = np.linalg.norm(tr.q[-1, was_inside] - centre, axis=1) - final_radius
    assert (gap > 0).all() and (gap < 1.5).all()  # at the edge, not run away
    assert r.metrics["collision_steps"] == 0


def test_land_lands_every_vehicle():
    r = lose("land", vehicle=2, at=3.0)
    assert r.metrics["lost"] == [2]
    assert r.trajectory.q[-1, :, 2].max() < 0.06
    assert r.log.t[-1] == pytest.approx(3.0)


def test_a_capt_plan_flies_fmoa_after_the_loss():
    r = lose("reassign", vehicle=1, at=2.0, seed=1, extra=["guidance.law=capt"])
    assert r.metrics["formation_rms_final"] < r.plan.tolerance
    assert r.metrics["lost_sphere_inside_steps"] == 0 and r.metrics["collision_steps"] == 0


def test_the_command_line_reports_the_loss(tmp_path):
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "flocking.cli", "formation", "formation-same-height",
        "--set", "faults.on_loss=reassign", "--set", "faults.lose=[{vehicle = 0, at = 2.5}]",
        "--set", "simulation.duration=10", "--out", str(out),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    m = json.loads((out / "metrics.json").read_text())
    assert m["on_loss"] == "reassign" and m["lost"] == [0] and m["reassigned_at"] == [2.5]
    assert m["time_to_reformation"] is not None
    assert "lose" in (out / "scenario.toml").read_text()


# ---------------------------------------------------------------- obstacles that change
@pytest.mark.parametrize("law", ["fmoa", "direct"])
def test_the_guidance_flies_round_a_sphere_that_appears_and_grows(law):
    """A reference flying straight at its goal meets a sphere that appears in its way after
    0.5 s and grows: the beta term (FMOA) or the safety layer (both) keep it out."""
    from flocking.formation.guidance import LawGuidance, formation_law
    from flocking.model.obstacles import Obstacles

    goal = np.array([[6.0, 0.0, 2.0], [6.0, 3.0, 2.0]])
    q = np.array([[0.0, 0.0, 2.0], [0.0, 3.0, 2.0]])
    g = LawGuidance(
        formation_law(law, 3.0, False, {"d_prime": 0.5, "r_safe": 0.5}), goal,
        Obstacles.none(3), 0.02, max_speed=2.0, leash=10.0, max_accel=3.0, d_safe=0.8,
    )  # fmt: skip
    p = np.zeros_like(q)
    centre = np.array([3.0, 0.05, 2.0])
    worst = np.inf
    for k in range(400):
        t = 0.02 * k
        if t >= 0.5:
            radius = min(0.3 + 0.5 * (t - 0.5), 1.0)
            sphere = Obstacles.from_lists(3, [(list(centre), radius)])
            g.set_obstacles(sphere)
            worst = min(worst, float(np.linalg.norm(q[0] - centre) - radius))
        sp, _ = g.setpoints(t, q, p)
        q, p = sp.position, sp.velocity  # the vehicles track their references exactly
    assert worst > 0
    np.testing.assert_allclose(q[1], goal[1], atol=0.05)  # the other one was not disturbed
    if law == "fmoa":  # round it and on to its goal (the safety layer alone only slides)
        assert np.linalg.norm(q[0] - goal[0]) < 0.5
    assert q[0, 0] > centre[0]  # past it


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 10), st.integers(0, 2**31), st.sampled_from(["paper", "sum", "bottleneck"]))
def test_remaining_slots_are_distinct_and_leave_covered_ones_out_when_they_can(m, seed, rule):
    slots = FormationSpec(count=10).slots()
    layers = row_layers(10)
    rng = np.random.default_rng(seed)
    q = rng.uniform([0, 0, 1], [9, 8, 3], (m, 3))
    clearance = rng.normal(0.5, 1.0, 10)
    slot_of, a = remaining_slots(q, slots, layers, rule, clearance)
    assert len(set(slot_of)) == m
    covered = clearance < 0
    used_covered = covered[slot_of].sum()
    assert used_covered == max(0, m - int((~covered).sum()))
    if used_covered:  # the least covered ones
        worst_used = clearance[slot_of][covered[slot_of]].min()
        unused = np.setdiff1d(np.flatnonzero(covered), slot_of)
        assert (clearance[unused] <= worst_used).all()
    np.testing.assert_allclose(a.distances, np.linalg.norm(q - slots[slot_of], axis=1))


def test_a_wide_layer_is_filled_by_one_transport_choice():
    """More subsets than MAX_SUBSETS: the extra slots come from one rectangular assignment,
    which for the sum of squares is the best subset (checked against trying them all on a
    layer just small enough to try)."""
    from flocking.formation import link_loss

    rng = np.random.default_rng(3)
    slots = np.column_stack([np.arange(16.0), np.zeros(16), np.full(16, 2.0)])
    layers = np.zeros(16, dtype=int)
    q = np.column_stack([rng.uniform(0, 15, 8), rng.uniform(-3, 3, 8), np.full(8, 2.0)])
    best = min(
        assign(q, slots[list(c)], "sumsq").value for c in itertools.combinations(range(16), 8)
    )  # 12,870 subsets
    assert comb(16, 8) > link_loss.MAX_SUBSETS
    slot_of, a = remaining_slots(q, slots, layers, "sumsq")
    assert len(set(slot_of.tolist())) == 8
    assert a.value == pytest.approx(best, rel=1e-12)


def test_the_commanded_velocity_bounds_a_lost_vehicle_that_was_accelerating():
    """A vehicle commanded 2 m/s but reported at 0.5 m/s (still accelerating) flies on at the
    commanded speed after the loss: its sphere grows from the faster one."""
    from flocking.formation.fleet import Observation
    from flocking.formation.loss_guidance import spheres_of

    plan = MissionPlan(SLOTS, LAYERS, max_speed=2.0, max_accel=2.0, lost_coast=3.0)
    q = SLOTS.copy()
    p = np.zeros_like(q)
    p[0] = [0.5, 0.0, 0.0]
    obs = Observation(0.0, q, p, np.full(len(q), 1.0), np.ones(len(q), dtype=bool))
    gone = np.zeros(len(q), dtype=bool)
    gone[0] = True
    slow = spheres_of(plan, gone, obs, np.zeros_like(q))
    cmd = np.zeros_like(q)
    cmd[0] = [2.0, 0.0, 0.0]
    fast = spheres_of(plan, gone, obs, cmd)
    assert fast.caps[0] > slow.caps[0] + 3.0 * 1.5 - 1e-9  # the 3 s coast at 2 instead of 0.5
    assert fast.radii[0] > slow.radii[0]
