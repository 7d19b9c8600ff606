"""The engine's seams, used through the public API as a user would: a plant, an observer, a law
with per-agent goals and a goal provider, each added without touching ``simulate``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.algorithms import OlfatiSaber, OlfatiSaberParams
from flocking.engine.simulation import SimConfig, default_plant, simulate
from flocking.engine.stepper import Stepper
from flocking.formation import assign
from flocking.model.settle import SettleRule
from flocking.model.world import SwarmState, Target, World
from flocking.runs.io import load_trajectory, save_trajectory

SPACING = 4.0


def hexagon_slots(center: np.ndarray) -> np.ndarray:
    """Six slots on a regular hexagon of side SPACING around ``center`` (2,) [m]."""
    ang = np.arange(6) * np.pi / 3
    return center + SPACING * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def formation_law() -> OlfatiSaber:
    # a lattice distance equal to the slot spacing: the alpha term agrees with the slots
    return OlfatiSaber(OlfatiSaberParams(d=SPACING, r=1.2 * SPACING), obstacle_term=False)


def test_a_per_agent_goal_formation_of_double_integrators_forms():
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-10.0, 10.0, size=(6, 2))
    slots = hexagon_slots(np.array([30.0, 5.0]))
    slots = slots[assign(np.c_[q0, np.zeros(6)], np.c_[slots, np.zeros(6)], "sumsq").permutation]
    world = World(target=Target(slots, np.zeros_like(slots)))
    config = SimConfig(dt=0.01, duration=40.0, record_every=50, stop_when_settled=False)
    traj = simulate(formation_law(), SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    error = np.linalg.norm(traj.q[-1] - slots, axis=1)
    assert error.max() < 0.2, error
    # the navigation target's track is recorded, one goal per agent
    assert traj.channels["goal_q"].shape == (traj.n_frames, 6, 2)
    np.testing.assert_array_equal(traj.channels["goal_q"][-1], slots)


@dataclass
class Carrot:
    """A planner's carrot: ``lead`` metres ahead of the flock's centre toward ``destination``."""

    destination: np.ndarray
    lead: float = 5.0  # less than the settle radius: judging the carrot would settle

    def steer(self, state: SwarmState):
        c = state.q.mean(axis=0)
        to_go = self.destination - c
        dist = np.linalg.norm(to_go)
        goal = self.destination if dist <= self.lead else c + to_go * (self.lead / dist)
        return goal, np.zeros_like(goal)


def test_a_goal_that_moves_with_the_flock_is_not_the_destination():
    """The settle test judges the destination, not the carrot the gamma term steers to."""
    rng = np.random.default_rng(0)
    q0 = rng.uniform(0.0, 10.0, size=(6, 2))
    dest = np.array([400.0, 0.0])
    world = World(target=Target(dest, np.zeros(2)), guide=Carrot(dest))
    rule = SettleRule(d=SPACING, r=1.2 * SPACING, radius=7.0, hold=2.0)
    config = SimConfig(dt=0.02, duration=30.0, record_every=25, settle=rule)
    traj = simulate(formation_law(), SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    assert traj.stop_reason == "duration"  # far from the destination: never settled
    goal = traj.channels["goal_q"]
    assert goal[-1, 0, 0] > goal[0, 0, 0] + 20.0  # the carrot moved with the flock
    np.testing.assert_array_equal(traj.target_q[-1], dest)
    assert np.linalg.norm(traj.q[-1].mean(axis=0) - dest) > 100.0


@dataclass(frozen=True)
class DraggedIntegrator:
    """A plant of our own: the double integrator with linear drag ``-k p`` and a speed channel."""

    k: float = 0.5

    def advance(self, state, law, world, nbrs, dt, t_next):
        u = law.control(state, world, nbrs) - self.k * state.p
        p_next, labels = law.redirect(state, world, nbrs, state.p + u * dt)
        return SwarmState(t_next, state.q + p_next * dt, p_next), labels

    def view(self, state):
        return state

    def channels(self, state):
        return {"speed": np.linalg.norm(state.p, axis=1)}


class PairDistanceLog:
    """An observer of our own: the closest pair before every step."""

    def __init__(self) -> None:
        self.closest: list[float] = []

    def before_step(self, state, nbrs) -> None:
        d = np.linalg.norm(state.q[:, None] - state.q[None], axis=2)
        self.closest.append(float(d[np.triu_indices(len(d), 1)].min()))


def test_a_plant_and_an_observer_of_our_own_plug_in(tmp_path):
    rng = np.random.default_rng(1)
    q0 = rng.uniform(-8.0, 8.0, size=(6, 2))
    slots = hexagon_slots(np.zeros(2))
    world = World(target=Target(slots, np.zeros_like(slots)))
    config = SimConfig(dt=0.01, duration=5.0, record_every=100, stop_when_settled=False)
    log = PairDistanceLog()
    traj = simulate(
        formation_law(),
        SwarmState(0.0, q0, np.zeros_like(q0)),
        world,
        config,
        plant=DraggedIntegrator(),
        observers=(log,),
    )
    assert len(log.closest) == 500 + 1  # every step, and the final state
    assert traj.channels["speed"].shape == (traj.n_frames, 6)
    np.testing.assert_allclose(traj.channels["speed"][-1], np.linalg.norm(traj.p[-1], axis=1))
    # the plant's drag differs from the double integrator
    plain = simulate(formation_law(), SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    assert not np.allclose(plain.q[-1], traj.q[-1])
    # channels survive a save and a load without io knowing them
    save_trajectory(traj, tmp_path / "t.npz")
    back = load_trajectory(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.channels["speed"], traj.channels["speed"])
    np.testing.assert_array_equal(back.channels["goal_q"], traj.channels["goal_q"])


def test_driving_the_stepper_by_hand_is_simulate():
    """A wall-clock loop that steps by itself sees exactly the states ``simulate`` records."""
    rng = np.random.default_rng(2)
    q0 = rng.uniform(0.0, 20.0, size=(12, 2))
    world = World(target=Target(np.array([60.0, 0.0]), np.zeros(2)))
    config = SimConfig(dt=0.02, duration=2.0, record_every=1, stop_when_settled=False)
    law = formation_law()
    traj = simulate(law, SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    # the plant simulate builds from the config: its integrator, limits and safety layer
    plant = default_plant(config)
    stepper = Stepper(law, plant, world, SwarmState(0.0, q0, np.zeros_like(q0)), 0.02)
    for k in range(1, 101):
        stepper.step()
        np.testing.assert_array_equal(stepper.state.q, traj.q[k])
        np.testing.assert_array_equal(stepper.state.p, traj.p[k])
    assert stepper.state.t == traj.t[-1]


def test_per_agent_goals_keep_their_agents_when_the_stepper_would_reorder():
    """Large flocks are stored in Morton order inside the stepper; goals given per agent in the
    caller's order must still belong to the same agents (reorder is refused for them)."""
    rng = np.random.default_rng(4)
    q0 = rng.uniform(0.0, 40.0, size=(30, 2))
    goals = q0[::-1] + 5.0  # each agent's own goal, far from its start
    world = World(target=Target(goals, np.zeros_like(goals)))
    config = SimConfig(
        dt=0.01, duration=1.0, record_every=100, stop_when_settled=False, reorder=True
    )
    law = OlfatiSaber(OlfatiSaberParams(c1_alpha=0.0, c2_alpha=0.0), obstacle_term=False)
    traj = simulate(law, SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    moved = traj.q[-1] - q0
    toward = np.einsum("ij,ij->i", moved, goals - q0)
    assert (toward > 0).all()


def test_the_settle_test_judges_each_agent_against_its_own_destination():
    """Agents on their own slots are settled; the same agents on each other's slots are not."""
    from flocking.model.settle import target_reached

    slots = hexagon_slots(np.zeros(2))
    rule = SettleRule(d=SPACING, r=1.2 * SPACING, radius=1.0)
    still = np.zeros_like(slots)
    assert target_reached(slots, still, slots, still, rule)
    assert not target_reached(slots[::-1], still, slots, still, rule)


def test_a_per_agent_velocity_with_a_shared_position_is_recorded():
    q0 = np.zeros((3, 2)) + np.arange(3)[:, None] * 5.0
    world = World(target=Target(np.zeros(2), np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])))
    config = SimConfig(dt=0.01, duration=0.5, record_every=10, stop_when_settled=False)
    traj = simulate(formation_law(), SwarmState(0.0, q0, np.zeros_like(q0)), world, config)
    assert traj.target_q.shape == (traj.n_frames, 3, 2)
    np.testing.assert_allclose(traj.target_q[-1], world.target.at(traj.t[-1])[0])


def test_obstacles_same_as_compares_every_sphere_and_wall():
    from flocking.model.obstacles import Obstacles

    a = Obstacles.from_lists(3, [([1.0, 2.0, 3.0], 0.5)], [([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])])
    b = Obstacles.from_lists(3, [([1.0, 2.0, 3.0], 0.5)], [([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])])
    assert a.same_as(b) and b.same_as(a)
    assert not a.same_as(
        Obstacles.from_lists(3, [([1.0, 2.0, 3.0], 0.6)], [([0.0] * 3, [0, 0, 1])])
    )
    assert not a.same_as(Obstacles.from_lists(3, [([1.0, 2.0, 3.0], 0.5)]))  # no wall
    assert not a.same_as(Obstacles.none(3))
