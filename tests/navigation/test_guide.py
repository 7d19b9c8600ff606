"""Guidance through ``World.guide``: the carrot waits for the rearmost agent, separated or stalled
agents get their own downhill goal, a moving destination is re-planned, and off changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target
from flocking.navigation.field import Grid, Planner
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


def test_per_agent_goals_for_separated_and_stalled_agents():
    g = _guide("per-agent", separation=30.0)
    f = g.plan_at(0.0).field
    flock = [[60.0, 30.0], [62.0, 32.0], [64.0, 28.0], [40.0, 0.0]]  # last: behind the wall
    q, _ = g.steer(_state(flock, [[1.0, 0.0]] * 3 + [[0.0, 0.0]]))
    d = f.value(np.asarray(flock))
    assert np.allclose(q[0], q[1]) and np.allclose(q[1], q[2])  # the flock's carrot
    assert not np.allclose(q[3], q[0])
    assert f.value(q[3:])[0] < d[3]  # its own goal is downhill
    assert np.linalg.norm(q[3] - flock[3]) < 15.0  # a few cells down its own path
    # the same agent making progress downhill keeps the carrot when it is not separated
    near = [[60.0, 30.0], [62.0, 32.0], [56.0, 24.0]]
    own = f.grid.centre_of(g.plan_at(0.0).own[f.lookup(np.asarray(near))])
    fast = (own - near) / np.linalg.norm(own - near, axis=1, keepdims=True)
    q_fast, _ = g.steer(_state(near, fast))
    assert np.allclose(q_fast[2], q_fast[0])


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
