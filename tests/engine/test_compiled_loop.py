"""The compiled step loop against the numpy reference, over whole trajectories (issue 23).

Every registered law, 2D and 3D, spheres and walls, the safety layer on (with a crowded start
so that the filter binds) and off, the explicit and the implicit integrator, the actuator limits
and FMOA's variants: the compiled loop (numba backend) and the Python loop on the numpy backend
must give the same frames, paths, labels, monitors and counters to 1e-9. Then the choice itself:
recorded, forced, refused.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flocking.algorithms import ALGORITHMS, FMOA
from flocking.algorithms.fmoa import FMOAParams
from flocking.core.compiled import numba_available
from flocking.engine.compiled_loop import LoopError
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

pytestmark = pytest.mark.skipif(not numba_available(), reason="the compiled loop needs numba")

TOL = 1e-9
LAWS = sorted(ALGORITHMS)


def scene(seed: int, dim: int, n: int = 30, walls: bool = True):
    """A flock heading through two spheres past a wall."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, 25.0, size=(n, dim)) + 8.0
    p = rng.normal(0.0, 1.0, size=(n, dim)) + np.r_[2.0, np.zeros(dim - 1)]
    centers = [[22.0] + [14.0] * (dim - 1), [34.0] + [26.0] * (dim - 1)]
    wall = [([-2.0] + [0.0] * (dim - 1), [1.0] + [0.0] * (dim - 1))] if walls else []
    obstacles = Obstacles.from_lists(dim, [(c, 3.0) for c in centers], wall)
    keep = obstacles.clearance(q) > 1.0
    q, p = q[keep], p[keep]
    target = Target(np.array([70.0] + [20.0] * (dim - 1)), np.zeros(dim))
    return SwarmState(0.0, q, p), World(obstacles, target)


def law_of(name: str, backend: str, **fmoa):
    entry = ALGORITHMS[name]
    prm = entry.params_class()
    if fmoa:
        prm = dataclasses.replace(prm, **fmoa)
    law = entry.build(prm)
    return type(law)(**{**law.__dict__, "backend": backend})


def both(law_name: str, state, world, cfg: SimConfig, **fmoa):
    fast = simulate(law_of(law_name, "numba", **fmoa), state, world, cfg, loop="compiled")
    ref = simulate(law_of(law_name, "numpy", **fmoa), state, world, cfg, loop="python")
    return fast, ref


def assert_same(fast, ref) -> None:
    assert fast.step_stats["loop"] == "compiled" and ref.step_stats["loop"] == "python"
    assert fast.stop_reason == ref.stop_reason
    np.testing.assert_array_equal(fast.t, ref.t)
    for name in ("q", "p", "path"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=TOL)
    if ref.labels is None:
        assert fast.labels is None
    else:
        np.testing.assert_array_equal(fast.labels, ref.labels)
    np.testing.assert_allclose(fast.min_clearance_steps, ref.min_clearance_steps, atol=TOL)
    np.testing.assert_array_equal(fast.inside_steps, ref.inside_steps)
    for key, value in ref.step_stats.items():
        if key == "loop":
            continue
        if isinstance(value, float):
            assert fast.step_stats[key] == pytest.approx(value, rel=TOL, abs=TOL), key
        else:
            assert fast.step_stats[key] == value, key


@pytest.mark.parametrize("law_name", LAWS)
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("safety", ["on", "off"])
def test_compiled_loop_matches_the_numpy_loop(law_name, dim, safety):
    state, world = scene(dim, dim)
    cfg = SimConfig(dt=0.01, duration=2.0, record_every=20, safety=safety)
    assert_same(*both(law_name, state, world, cfg))


def crowd(seed: int, dim: int, n: int = 16):
    """Agents packed about 1.5 m apart near a sphere and a wall: the safety filter binds."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, 6.0, size=(n, dim)) + 8.0
    p = rng.normal(0.0, 0.3, size=(n, dim))
    wall = ([-2.0] + [0.0] * (dim - 1), [1.0] + [0.0] * (dim - 1))
    obstacles = Obstacles.from_lists(dim, [([20.0] * dim, 3.0)], [wall])
    return SwarmState(0.0, q, p), World(obstacles, Target(np.full(dim, 40.0), np.zeros(dim)))


# The filter's active set is discontinuous in the velocities: a constraint within rounding of
# its boundary may bind in one backend and not in the other, and the trajectories part (the
# numpy and numba backends of the Python loop do so as well, e.g. seed 2 in 2D). These seeds
# have no such constraint.
@pytest.mark.parametrize("law_name", LAWS)
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1])
def test_a_crowded_start_where_the_filter_binds(law_name, dim, seed):
    state, world = crowd(seed, dim)
    cfg = SimConfig(dt=0.01, duration=1.0, record_every=10, safety="on")
    fast, ref = both(law_name, state, world, cfg)
    if dim == 2:
        assert ref.step_stats["safety_corrected"] > 0  # the filter bound: the Python half ran
    assert_same(fast, ref)


@pytest.mark.parametrize(
    "cfg",
    [
        SimConfig(dt=0.01, duration=1.5, record_every=7, integrator="explicit", safety="off"),
        SimConfig(dt=0.01, duration=1.5, record_every=25, max_speed=2.5, max_accel=20.0),
        SimConfig(dt=0.02, duration=1.5, record_every=3, skin=0.0),
        SimConfig(dt=0.01, duration=1.5, record_every=25, reorder=True),
    ],
    ids=["explicit", "limits", "skin0", "reorder"],
)
@pytest.mark.parametrize("law_name", ["fmoa", "olfati-saber"])
def test_loop_settings(law_name, cfg):
    state, world = scene(3, 2)
    assert_same(*both(law_name, state, world, cfg))


@pytest.mark.parametrize(
    "variant",
    [
        {"magnitude": "euclidean"},
        {"magnitude": "sigma"},
        {"stall": "literal"},
        {"beta": "judged"},
    ],
    ids=lambda v: "-".join(f"{k}={x}" for k, x in v.items()),
)
def test_fmoa_variants(variant):
    state, world = scene(5, 2)
    state = SwarmState(0.0, state.q, 0.05 * state.p)  # slow agents: the stall rule acts
    cfg = SimConfig(dt=0.01, duration=1.5, record_every=25)
    assert_same(*both("fmoa", state, world, cfg, **variant))


def test_spheres_only_and_no_obstacles_and_no_target():
    state, world = scene(7, 2, walls=False)
    cfg = SimConfig(dt=0.01, duration=1.0, record_every=25)
    assert_same(*both("fmoa", state, world, cfg))
    free = World(Obstacles.none(2), world.target)
    assert_same(*both("fmoa", state, free, cfg))
    idle = World(world.obstacles, None)
    assert_same(*both("olfati-saber", state, idle, cfg))


def test_the_settle_stop_is_the_same():
    """A run that settles stops at the same frame in both loops."""
    rng = np.random.default_rng(0)
    q = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1).reshape(-1, 2) * 7.0
    q = q + rng.uniform(-0.2, 0.2, q.shape)
    state = SwarmState(0.0, q, np.zeros_like(q))
    world = World(Obstacles.none(2), Target(q.mean(axis=0) + [3.0, 0.0], np.zeros(2)))
    cfg = SimConfig(dt=0.01, duration=60.0, record_every=25)
    fast, ref = both("fmoa", state, world, cfg)
    assert ref.stop_reason == "settled"
    assert_same(fast, ref)


def test_the_choice_is_recorded_and_can_be_forced(monkeypatch):
    state, world = scene(0, 2)
    cfg = SimConfig(dt=0.01, duration=0.2)
    law = FMOA(FMOAParams(), backend="numba")
    assert simulate(law, state, world, cfg).step_stats["loop"] == "compiled"
    monkeypatch.setenv("FLOCKING_LOOP", "python")
    assert simulate(law, state, world, cfg).step_stats["loop"] == "python"
    monkeypatch.setenv("FLOCKING_LOOP", "compiled")
    numpy_law = FMOA(FMOAParams(), backend="numpy")
    with pytest.raises(LoopError, match="backend"):
        simulate(numpy_law, state, world, cfg)
    monkeypatch.setenv("FLOCKING_LOOP", "fastest")
    with pytest.raises(LoopError, match="fastest"):
        simulate(law, state, world, cfg)
    monkeypatch.delenv("FLOCKING_LOOP")
    # a Python observer keeps the Python loop
    seen = []

    class Count:
        def before_step(self, state, nbrs):
            seen.append(state.t)

    traj = simulate(law, state, world, cfg, observers=(Count(),))
    assert traj.step_stats["loop"] == "python" and len(seen) == 21


def run_stepper(law_name: str, backend: str, state, world, steps: int, parallel: bool | None):
    """``steps`` steps of a Stepper with the default plant; compiled when ``parallel`` is not
    None (then with the given pair-sum kernels), else the Python loop."""
    from flocking.engine.compiled_loop import CompiledLoop
    from flocking.engine.simulation import default_plant
    from flocking.engine.stepper import Stepper

    st = Stepper(law_of(law_name, backend), default_plant(SimConfig()), world, state, 0.01)
    if parallel is None:
        for _ in range(steps):
            st.step()
    else:
        CompiledLoop(st, parallel=parallel).advance(steps)
    return st


@pytest.mark.parametrize("law_name", ["fmoa", "olfati-saber"])
@pytest.mark.parametrize("dim", [2, 3])
def test_the_parallel_pair_sums_match_and_do_not_depend_on_the_threads(law_name, dim):
    import numba

    state, world = scene(20 + dim, dim, n=60)
    ref = run_stepper(law_name, "numpy", state, world, 150, None)
    runs = {}
    threads = [1, 2] if numba.config.NUMBA_NUM_THREADS >= 2 else [1]
    before = numba.get_num_threads()
    try:
        for k in threads:
            numba.set_num_threads(k)
            runs[k] = run_stepper(law_name, "numba", state, world, 150, True)
    finally:
        numba.set_num_threads(before)
    one = runs[1]
    np.testing.assert_allclose(one.state.q, ref.state.q, rtol=0, atol=TOL)
    np.testing.assert_allclose(one.state.p, ref.state.p, rtol=0, atol=TOL)
    np.testing.assert_allclose(one.path, ref.path, rtol=0, atol=TOL)
    assert one.step_stats()["collision_steps"] == ref.step_stats()["collision_steps"]
    for st in runs.values():  # every thread count: the same numbers (to 1e-12; in fact exactly)
        np.testing.assert_allclose(st.state.q, one.state.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(st.state.p, one.state.p, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(st.labels, one.labels)
        assert st.step_stats() == one.step_stats()


ONE_SIGNATURE = """
import numpy as np
from flocking.algorithms import FMOA, OlfatiSaber
from flocking.algorithms.kernels import fmoa_kernel, loop_kernel
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

cfg = SimConfig(dt=0.05, duration=0.5, record_every=5)
for dim in (2, 3):
    rng = np.random.default_rng(dim)
    q, p = rng.uniform(0.0, 20.0, (12, dim)), rng.normal(0.0, 1.0, (12, dim))
    obstacles = Obstacles.from_lists(dim, [([30.0] * dim, 3.0)], [])
    goal = np.full(dim, 60.0)
    frozen = goal.copy()
    frozen.setflags(write=False)
    for position in (goal, frozen, list(goal), np.broadcast_to(goal, (dim,))):
        world = World(obstacles, Target(position, np.zeros(dim)))
        for law in (FMOA(backend="numba"), OlfatiSaber(backend="numba")):
            simulate(law, SwarmState(0.0, q, p), world, cfg, loop="compiled")
            simulate(law, SwarmState(0.0, q, p), world, cfg, loop="python")
print(len(loop_kernel.run_steps.signatures), len(fmoa_kernel.fmoa_decide.signatures))
"""


def test_one_compiled_signature_whatever_arrays_the_caller_passes():
    """A target given as a list, a writeable, a read-only or a broadcast array, in 2D and 3D,
    through both loops: one machine-code signature of the loop kernel and of FMOA's decision
    (numba compiles a read-only array as another one, and the loop kernel takes ~20 s to
    compile on a fresh install)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", ONE_SIGNATURE], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["1", "1"]
