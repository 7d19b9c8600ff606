"""Whole runs with the safety layer: compressed starts never collide, in 2D and 3D, both laws;
with it off the literal laws do (so the count can fail)."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.engine.simulation import SimConfig, simulate
from flocking.engine.stepper import CollisionMonitor, MotionMonitor
from flocking.model.metrics import success_flags
from flocking.model.world import SwarmState
from flocking.runs.runner import run_scenario
from flocking.scenarios import load_scenario


def compressed(algorithm, dim, safety, seed=0, duration=8.0):
    region = "[[0.0,0.0],[40.0,40.0]]" if dim == 2 else "[[0.0,0.0,0.0],[22.0,22.0,22.0]]"
    sets = [
        f"agents.region={region}",
        f"simulation.duration={duration}",
        f'simulation.safety="{safety}"',
        "simulation.record_every=5",
    ]
    if dim == 3:
        sets += [
            "dim=3",
            "agents.velocity=[0.0,0.0,0.0]",
            "target.position=[200.0,20.0,20.0]",
            "target.velocity=[0.0,0.0,0.0]",
            "obstacles.spheres=[]",
        ]
    return run_scenario(load_scenario("paper", sets, algorithm=algorithm, seed=seed)).metrics


@pytest.mark.parametrize("algorithm", ["fmoa", "olfati-saber"])
@pytest.mark.parametrize("dim", [2, 3])
def test_compressed_start_never_collides_with_safety_on(algorithm, dim):
    m = compressed(algorithm, dim, "on")
    assert m["collision_steps"] == 0
    assert m["min_distance"] >= 1.0
    assert m["agent_steps_inside"] == 0


def test_compressed_start_collides_with_safety_off():
    m = compressed("fmoa", 2, "off")
    assert m["collision_steps"] > 0
    assert m["min_distance"] < 1.0
    assert not success_flags(m)["collision_free"]


def test_collision_monitor_counts_pairs_per_step():
    from flocking.core.neighborhood import Neighborhood

    mon = CollisionMonitor(1.0)
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.9, 0.0], [5.0, 0.0]])
    state = SwarmState(0.0, q, np.zeros_like(q))
    mon.before_step(state, Neighborhood.build(q, 8.8))
    mon.before_step(state, Neighborhood.build(q, 8.8))
    assert mon.collision_steps == 2 * 3  # (0,1), (0,2), (1,2) at two steps
    assert mon.min_distance == pytest.approx(0.4)


def test_motion_monitor_peaks():
    from flocking.core.neighborhood import Neighborhood

    mon = MotionMonitor(0.1)
    q = np.zeros((2, 2))
    nb = Neighborhood.build(q, 1.0)
    mon.before_step(SwarmState(0.0, q, np.array([[1.0, 0.0], [0.0, 0.0]])), nb)
    mon.before_step(SwarmState(0.1, q, np.array([[1.0, 0.0], [0.0, 3.0]])), nb)
    assert mon.peak_speed == 3.0
    assert mon.peak_accel == pytest.approx(30.0)


def test_success_requires_no_collision():
    base = {"agent_steps_inside": 0, "settled": True, "final_largest_component": 1.0}
    assert success_flags({**base, "collision_steps": 0})["success"]
    assert not success_flags({**base, "collision_steps": 3})["success"]
    assert not success_flags({**base, "collision_steps": None})["success"]


def test_max_accel_limits_the_change_of_velocity():
    from flocking.algorithms import make_law
    from flocking.model.world import World

    rng = np.random.default_rng(0)
    q = rng.uniform(0, 20, (30, 2))
    q = q[np.all(np.linalg.norm(q[:, None] - q[None], axis=2) + np.eye(30) * 9 >= 1.0, axis=1)]
    cfg = SimConfig(dt=0.01, duration=2.0, record_every=1, stop_when_settled=False,
                    max_accel=5.0, safety="off")  # fmt: skip
    traj = simulate(make_law("olfati-saber-alpha"), SwarmState(0.0, q, np.zeros_like(q)), World(),
                    cfg)  # fmt: skip
    assert traj.step_stats["peak_accel"] <= 5.0 * (1 + 1e-9)
    free = simulate(make_law("olfati-saber-alpha"), SwarmState(0.0, q, np.zeros_like(q)), World(),
                    SimConfig(dt=0.01, duration=2.0, record_every=1, stop_when_settled=False,
                              safety="off"))  # fmt: skip
    assert free.step_stats["peak_accel"] > 5.0


def test_summary_takes_the_per_step_minimum_distance_and_peaks():
    """Two agents crossing between recorded frames: the frames miss the closest approach, the
    per-step monitor does not."""
    from flocking.algorithms import make_law
    from flocking.model.metrics import summary
    from flocking.model.settle import SettleRule
    from flocking.model.world import World

    q = np.array([[0.0, 0.0], [30.0, 0.6]])  # they pass at t = 3 s
    p = np.array([[5.0, 0.0], [-5.0, 0.0]])
    cfg = SimConfig(dt=0.01, duration=8.0, record_every=400, stop_when_settled=False,
                    safety="off")  # fmt: skip
    law = make_law("olfati-saber-alpha", {"c1_alpha": 0.0, "c2_alpha": 0.0})  # free flight
    traj = simulate(law, SwarmState(0.0, q, p), World(), cfg)
    m = summary(traj, World().obstacles, SettleRule())
    assert m["min_distance"] == pytest.approx(0.6, abs=1e-9)
    assert m["collision_steps"] > 0
    assert m["peak_speed"] == pytest.approx(5.0)
    assert m["peak_accel"] == pytest.approx(0.0, abs=1e-9)
    loaded = type(traj)(**{**traj.__dict__, "step_stats": {}})
    m2 = summary(loaded, World().obstacles, SettleRule())
    assert m2["collision_steps"] is None and m2["min_distance"] > 0.6


def test_speed_cap_holds_with_the_safety_layer():
    m = compressed("fmoa", 2, "on", duration=4.0)
    assert m["peak_speed"] > 3.0  # the compressed start is fast without a cap
    region = "[[0.0,0.0],[40.0,40.0]]"
    sets = [f"agents.region={region}", "simulation.duration=4.0", "simulation.max_speed=3.0"]
    capped = run_scenario(load_scenario("paper", sets, seed=0)).metrics
    assert capped["peak_speed"] <= 3.0 * (1 + 1e-12)
    assert capped["collision_steps"] == 0
