"""Guidance through ``World.guide``: the carrot waits for the rearmost agent, per-agent targets
are each agent's own path in line of sight, a moving destination is re-planned, and off changes
nothing."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target
from flocking.navigation.field import Grid, Planner, segment_clearance
from flocking.navigation.guide import GuidanceSettings, PathGuide
from flocking.scenarios import ScenarioError, build_run, load_scenario

WALL = Obstacles.from_lists(2, [([50.0, y], 3.0) for y in np.arange(-20.0, 21.0, 4.0)])
GOAL = np.array([90.0, 0.0])


def _guide(mode="carrot", velocity=(0.0, 0.0), **kw) -> PathGuide:
    grid = Grid.covering([-20.0, -50.0], [110.0, 50.0], 1.0)
    target = Target(GOAL.copy(), np.array(velocity, float))
    return PathGuide(
        Planner(grid, WALL, 3.0), target, np.zeros((1, 2)), GuidanceSettings(mode, **kw)
    )


def _state(q, p=None, t=0.0) -> SwarmState:
    q = np.asarray(q, float)
    return SwarmState(t, q, np.zeros_like(q) if p is None else np.asarray(p, float))


def test_the_carrot_waits_for_the_rearmost_agent():
    g = _guide(lookahead=15.0)
    rear = [-10.0, 0.0]
    q1, _ = g.steer(_state([rear, [20.0, 5.0], [25.0, -5.0]]))
    q2, _ = g.steer(_state([rear, [35.0, 25.0], [40.0, -20.0]]))  # the front moved on
    assert np.allclose(q1, q1[0]) and np.allclose(q1[0], q2[0])  # one carrot, where it was
    f = g.plan_at(0.0).field
    d_rear = f.value(np.array([rear]))[0]
    assert f.value(q1[:1])[0] == pytest.approx(d_rear - 15.0, abs=2.0)
    q3, _ = g.steer(_state([[10.0, 0.0], [20.0, 5.0]]))  # the rearmost caught up
    assert f.value(q3[:1])[0] < f.value(q1[:1])[0] - 10.0


def test_the_carrot_goes_round_the_wall_and_ends_at_the_destination():
    g = _guide()
    assert np.abs(g.path[:, 1]).max() > 20.0  # round an end of the wall, not through it
    q, p = g.steer(_state([[85.0, 0.0], [88.0, 3.0]]))
    assert np.allclose(q, GOAL) and np.allclose(p, 0.0)


def test_per_agent_each_agent_steers_at_its_own_path_in_sight():
    g = _guide("per-agent", velocity=(0.0, 0.0))
    f = g.plan_at(0.0).field
    behind = [40.0, 2.0]  # the wall between it and the destination
    open_ = [60.0, 30.0]  # past the wall's end: the destination in sight
    q, p = g.steer(_state([behind, open_]))
    assert np.allclose(q[1], GOAL) and np.allclose(p, 0.0)  # as without guidance
    # the one behind the wall: a point round the wall's end, in sight, down its own path
    assert abs(q[0, 1]) > 20.0 + 3.0 and q[0, 0] < 60.0
    assert segment_clearance(np.array([behind]), q[:1], WALL)[0] > 3.0
    assert f.value(q[:1])[0] < f.value(np.array([behind]))[0] - 10.0
    # the farthest such point: the next cell down the path is not in sight from the agent's cell
    cell = f.lookup(np.array([behind]))
    nxt = f.grid.centre_of(f.successor[f.lookup(q[:1])])
    sight = g.plan_at(0.0).sight
    assert segment_clearance(f.grid.centre_of(cell), nxt, WALL)[0] <= sight.clearance
    # answers are pure: the same state, the same targets
    assert np.array_equal(g.steer(_state([behind, open_]))[0], q)


def test_per_agent_goes_straight_where_the_grid_path_bends():
    # no obstacle in the way: the 8-neighbour path from (0, 40) to (90, 0) runs diagonally then
    # along the axis; the target is the destination, straight ahead
    grid = Grid.covering([-20.0, -50.0], [110.0, 50.0], 1.0)
    far = Obstacles.from_lists(2, [([0.0, -45.0], 2.0)])
    g = PathGuide(
        Planner(grid, far, 3.0), Target(GOAL.copy(), np.zeros(2)), np.array([[0.0, 40.0]]),
        GuidanceSettings("per-agent"),
    )  # fmt: skip
    path = g.path
    u = (GOAL - [0.0, 40.0]) / np.linalg.norm(GOAL - [0.0, 40.0])
    rel = path - [0.0, 40.0]
    line = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])  # distance from the straight line
    assert line.max() > 5.0  # the grid path bends away from the straight line
    q, _ = g.steer(_state([[0.0, 40.0]]))
    assert np.allclose(q[0], GOAL)


def test_a_moving_destination_is_re_planned_at_its_rate_and_answers_are_pure():
    g = _guide(velocity=(0.0, 2.0), replan_period=2.0)
    s = _state([[0.0, 0.0], [5.0, 5.0]], t=4.5)
    a = g.steer(s)
    b = g.steer(s)
    assert np.array_equal(a[0], b[0])
    assert g.stats.plans == 2  # t = 0 and t = 4 (floor(4.5 / 2) 2)
    assert g.plan_at(4.5).field.goal[1] == pytest.approx(8.0)
    g.steer(_state([[0.0, 0.0]], t=7.0))
    assert g.stats.as_metrics()["replans"] == 2


def test_off_changes_nothing_and_guidance_is_built_when_on():
    off = load_scenario("u-trap")
    assert "guidance" not in off.to_dict()
    assert build_run(off).world.guide is None
    on = load_scenario("u-trap", overrides=['guidance.global="carrot"'])
    assert on.to_dict()["guidance"]["global"] == "carrot"
    assert isinstance(build_run(on).world.guide, PathGuide)
    with pytest.raises(ScenarioError, match="guidance.resolution: must be > 0"):
        load_scenario("u-trap", overrides=['guidance.global="carrot"', "guidance.resolution=0"])


def test_the_carrot_moves_along_the_path_at_the_given_speed():
    g = _guide(lookahead=15.0, speed=1.5)
    q, p = g.steer(_state([[-10.0, 0.0], [0.0, 5.0]]))
    assert np.allclose(np.linalg.norm(p, axis=1), 1.5)
    f = g.plan_at(0.0).field
    # a step along p_r lowers D: the carrot's velocity points down the path
    assert f.value(q[:1] + 3.0 * p[:1] / 1.5)[0] < f.value(q[:1])[0]
    q_end, p_end = g.steer(_state([[85.0, 0.0]]))
    assert np.allclose(q_end, GOAL) and np.allclose(p_end, 0.0)  # the destination's own


def test_a_re_plan_searches_only_as_far_as_the_agents_and_answers_as_a_full_one():
    g = _guide("per-agent", velocity=(0.5, 0.0), replan_period=1.0)
    near = _state([[40.0, 2.0], [60.0, 30.0], [20.0, -10.0]], t=3.5)
    q, _ = g.steer(near)
    plan = g.plan_at(3.5, near.q)
    assert plan.limit is not None and not np.isfinite(plan.field.distance).all()
    # the limit is the triangle inequality's bound from the plan of t = 0, which is tighter
    # than twice the straight distance here
    f0 = g.plan_at(0.0).field
    bound = f0.distance[f0.lookup(near.q)].max() + f0.value(plan.field.goal[None])[0]
    assert (
        plan.limit <= bound + 2.0
        and plan.limit < 2.0 * np.linalg.norm(near.q - plan.field.goal, axis=1).max()
    )
    full = _guide("per-agent", velocity=(0.5, 0.0), replan_period=1.0)
    full._plans[3] = full._plan(3)  # the same destination, searched over the whole grid
    assert full.plan_at(3.5).limit is None
    assert np.array_equal(full.steer(near)[0], q)
    # an agent beyond the searched part: searched again in full, the same answer as a full plan
    wide = _state([[40.0, 2.0], [-19.0, -49.0]], t=3.5)
    assert np.array_equal(g.steer(wide)[0], full.steer(wide)[0])


def test_a_moving_destination_in_every_agents_sight_needs_no_plan():
    g = _guide("per-agent", velocity=(0.5, 0.0), replan_period=1.0)
    past = _state([[60.0, 2.0], [70.0, 30.0], [65.0, -10.0]], t=3.5)  # all beyond the wall
    q, p = g.steer(past)
    assert g.stats.plans == 1 and 3 not in g._plans  # only the first plan, at t = 0
    assert np.allclose(q, GOAL + [1.75, 0.0]) and np.allclose(p, [0.5, 0.0])
    behind = _state([[60.0, 2.0], [20.0, 0.0]], t=3.5)  # one of them behind it: planned
    g.steer(behind)
    assert g.stats.plans == 2 and 3 in g._plans


def test_the_answer_without_a_plan_is_the_planned_one():
    rng = np.random.default_rng(7)
    lazy = _guide("per-agent", velocity=(1.5, -0.5), replan_period=1.0)
    planned = _guide("per-agent", velocity=(1.5, -0.5), replan_period=1.0)
    planned.all_see = lambda k, q: False  # plans every period it is asked
    for t in np.arange(0.25, 12.0, 0.5):
        q = rng.uniform([-15.0, -45.0], [105.0, 45.0], size=(6, 2))
        if rng.random() < 0.5:  # often all of them past the wall
            q[:, 0] = rng.uniform(56.0, 105.0, size=6)
        s = _state(q, t=t)
        a, b = lazy.steer(s), planned.steer(s)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert lazy.stats.plans < planned.stats.plans


def test_the_plan_keeps_the_laws_obstacle_range_r_prime():
    from flocking.navigation.wiring import clearance_of

    assert clearance_of(load_scenario("dense-field")) == pytest.approx(1.2 * 0.6 * 7.0)
    assert clearance_of(load_scenario("dense-field", overrides=["d_prime=5.0"])) == 6.0
    assert clearance_of(load_scenario("dense-field", overrides=["r_prime=7.5"])) == 7.5
    # a law whose parameters have no obstacle range: the default laws' derivation of one
    from types import SimpleNamespace

    assert clearance_of(SimpleNamespace(params={"d": 10.0})) == pytest.approx(7.2)
    assert clearance_of(SimpleNamespace(params={"d_prime": 5.0})) == pytest.approx(6.0)
    scen = load_scenario("dense-field", overrides=['guidance.global="per-agent"'])
    guide = build_run(scen).world.guide
    assert guide.planner.clearance == pytest.approx(5.04)
    # the path keeps r' (less half a cell) from every circle: grown by d', the dense field's
    # 11 m gaps, which a lattice at d = 7 m does not enter in single file, stayed open
    path = guide.path
    gaps = segment_clearance(path[:-1], path[1:], guide.planner.obstacles)
    assert gaps.min() > 5.04 - guide.planner.grid.h / 2
