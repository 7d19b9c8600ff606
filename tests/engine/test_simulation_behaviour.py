"""Behaviour of whole runs: free flocking, obstacle safety, reaching the destination,
determinism and golden trajectories. The long runs are marked ``slow``."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from flocking.algorithms import OlfatiSaber, OlfatiSaberParams, make_law
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.metrics import frame_metrics
from flocking.model.settle import SettleRule
from flocking.model.world import SwarmState, Target, World
from flocking.runs.runner import run_scenario
from flocking.scenarios import build_run, load_scenario
from flocking.scenarios.placement import place_agents
from flocking.scenarios.schema import AgentsSpec

GOLDEN = Path(__file__).resolve().parents[1] / "golden"


def _load_make_golden():
    spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- free flocking -------------------------------------------------------------------------------


def perturbed_lattice(rng: np.random.Generator, rows: int = 5, cols: int = 10) -> np.ndarray:
    """A triangular lattice of spacing 1.1 d with +-1 m uniform noise: connected at r = 8.8."""
    d = 7.0 * 1.1
    pts = [
        (c * d + (r % 2) * d / 2.0, r * d * math.sqrt(3.0) / 2.0)
        for r in range(rows)
        for c in range(cols)
    ]
    return np.array(pts) + rng.uniform(-1.0, 1.0, size=(rows * cols, 2))


def free_run(law, q, p, world=None, duration=40.0):
    world = World() if world is None else world
    config = SimConfig(dt=0.02, duration=duration, record_every=250, stop_when_settled=False)
    traj = simulate(law, SwarmState(0.0, q, p), world, config)
    return frame_metrics(traj, world.obstacles, SettleRule(d=7.0, r=8.8))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_algorithm_1_free_flocking_forms_a_quasi_lattice(seed):
    """Olfati-Saber's Algorithm 1 from a connected, perturbed start: one quasi-lattice.

    (From a uniform start with 3 m separation Algorithm 1 fragments: the compressed start pushes
    groups apart beyond r, as Olfati-Saber 2006 reports for Algorithm 1; with the navigation
    term, Algorithm 2, it does not: see the next test.)"""
    rng = np.random.default_rng(seed)
    q = perturbed_lattice(rng)
    p = rng.uniform(-0.1, 0.1, size=q.shape)
    fm = free_run(make_law("olfati-saber-alpha"), q, p)
    assert fm.deviation_energy[0] > 0.003  # the start is not already a lattice
    assert fm.deviation_energy[-1] < 0.01 * fm.deviation_energy[0]
    assert fm.deviation_energy[-1] < 0.01
    assert fm.largest_component[-1] == 1.0
    assert fm.min_distance[-1] > 0.85 * 7.0
    assert fm.velocity_mismatch[-1] < 5e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_algorithm_2_from_a_uniform_start_forms_one_quasi_lattice(seed):
    """alpha + gamma (static destination) from 50 agents uniform in [0, 60]^2, 3 m apart."""
    rng = np.random.default_rng(seed)
    spec = AgentsSpec(
        count=50,
        region=((0.0, 0.0), (60.0, 60.0)),
        min_separation=3.0,
        velocity=(0.0, 0.0),
        velocity_jitter=0.1,
    )
    q, p = place_agents(spec, rng)
    law = OlfatiSaber(OlfatiSaberParams(), obstacle_term=False)
    world = World(target=Target(np.array([30.0, 30.0]), np.zeros(2)))
    fm = free_run(law, q, p, world, duration=60.0)
    assert fm.deviation_energy[-1] < 0.01
    assert fm.largest_component[-1] == 1.0
    assert fm.min_distance[-1] > 0.7 * 7.0


# --- built-in scenarios (slow) -------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["olfati-saber", "fmoa"])
def test_split_rejoin_no_agent_inside_an_obstacle(algorithm):
    m = run_scenario(load_scenario("split-rejoin", algorithm=algorithm)).metrics
    assert m["agent_steps_inside"] == 0
    assert m["min_clearance"] > 0
    assert m["final_largest_component"] == 1.0  # and the flock rejoined


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["olfati-saber", "fmoa"])
def test_paper_scenario_reaches_the_destination_safely(algorithm):
    res = run_scenario(load_scenario("paper", algorithm=algorithm))
    m = res.metrics
    assert m["settled"]
    assert m["stop_reason"] == "settled"
    assert m["agent_steps_inside"] == 0
    assert m["min_clearance"] > 0
    assert math.isfinite(m["flocking_path_length"]) and m["flocking_path_length"] > 0
    # at the end the flock's centre is at the destination
    centre = res.trajectory.q[-1].mean(axis=0)
    assert np.linalg.norm(centre - res.trajectory.target_q[-1]) <= 7.0


# --- determinism ---------------------------------------------------------------------------------

SMALL = ["agents.count=20", "simulation.duration=6.0", "stop.when_settled=false"]


def small_run(algorithm: str, seed: int):
    setup = build_run(load_scenario("paper", SMALL, algorithm=algorithm, seed=seed))
    return simulate(setup.law, setup.initial, setup.world, setup.config)


@pytest.mark.parametrize("algorithm", ["olfati-saber", "fmoa"])
def test_same_scenario_and_seed_give_bit_identical_trajectories(algorithm):
    a = small_run(algorithm, 3)
    b = small_run(algorithm, 3)
    for field in ("t", "q", "p", "path", "min_clearance_steps", "inside_steps"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    if a.case is not None:
        assert np.array_equal(a.case, b.case)


@pytest.mark.parametrize("algorithm", ["olfati-saber", "fmoa"])
def test_different_seeds_give_different_trajectories(algorithm):
    a = small_run(algorithm, 3)
    b = small_run(algorithm, 4)
    assert not np.array_equal(a.q[0], b.q[0])
    assert a.q.shape != b.q.shape or not np.array_equal(a.q, b.q)


# --- golden trajectories -------------------------------------------------------------------------


@pytest.mark.parametrize("algorithm", ["olfati-saber", "fmoa"])
def test_golden_trajectory(algorithm, each_backend):
    """Bit-for-bit (to 1e-9) the stored results; see tests/golden/make_golden.py to regenerate."""
    mg = _load_make_golden()
    path = mg.golden_path(algorithm)
    assert path.exists(), f"missing {path}: run tests/golden/make_golden.py"
    golden = np.load(path)
    now = mg.arrays(mg.run(algorithm, each_backend))
    assert set(now) == set(golden.files)
    for key in ("t", "q", "p", "path"):
        np.testing.assert_allclose(now[key], golden[key], rtol=1e-9, atol=1e-12, err_msg=key)
    if "case" in golden.files:
        np.testing.assert_array_equal(now["case"], golden["case"])


def test_golden_runs_exercise_the_obstacle_rules():
    """The golden runs are not trivial: FMOA turns agents and Olfati-Saber's beta term acts."""
    mg = _load_make_golden()
    fmoa = np.load(mg.golden_path("fmoa"))
    assert len(set(fmoa["case"].ravel().tolist()) - {0, 5}) >= 2
    os_golden = np.load(mg.golden_path("olfati-saber"))
    clearance = mg.WORLD.obstacles.clearance(os_golden["q"]).min()
    assert clearance < 4.2  # within d' of the obstacle: phi_beta is non-zero
