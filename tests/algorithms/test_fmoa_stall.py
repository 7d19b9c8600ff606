"""FMOA's stall rule (this project's extension): an agent at rest in front of an obstacle with
the destination behind it is judged by its gamma pull, so it slides round; the literal rule
leaves it there. Both backends."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.algorithms import FMOA, FMOAParams
from flocking.algorithms.fmoa_cases import Case
from flocking.core.compiled import numba_available
from flocking.core.neighborhood import Neighborhood
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

BACKENDS = ["numpy", "numba"] if numba_available() else ["numpy"]
WORLD = World(
    Obstacles.from_lists(2, [([10.0, 0.0], 3.0)]), Target(np.array([30.0, 0.0]), np.zeros(2))
)


def resting_agent():
    """One agent at rest 4 m in front of the circle, the destination right behind it, slightly
    off the axis so the side of the turn is decided."""
    q = np.array([[3.0, 0.05]])
    return SwarmState(0.0, q, np.zeros_like(q))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_resting_agent_is_turned_to_the_tangent(backend):
    law = FMOA(FMOAParams(), backend=backend)
    state = resting_agent()
    nbrs = Neighborhood.build(state.q, law.r)
    p, case = law.redirect(state, WORLD, nbrs, np.zeros((1, 2)))
    assert case[0] == Case.C
    z = np.linalg.norm(state.q[0] - WORLD.target.position)
    cruise = law.params.c1_gamma * z / np.sqrt(1 + z * z) / law.params.c2_gamma
    assert np.linalg.norm(p[0]) == pytest.approx(cruise)  # the gamma term's cruise speed
    assert p[0, 1] > 0  # the destination's side (q_y > 0), away from the axis
    literal = FMOA(FMOAParams(stall="literal"), backend=backend)
    p_lit, _ = literal.redirect(state, WORLD, nbrs, np.zeros((1, 2)))
    assert np.array_equal(p_lit, np.zeros((1, 2)))


def test_both_backends_turn_stalled_agents_alike():
    if len(BACKENDS) < 2:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(4)
    q = np.column_stack([rng.uniform(0, 5, 30), rng.uniform(-8, 8, 30)])
    p = rng.uniform(-0.12, 0.12, q.shape)  # many below stall_speed
    state = SwarmState(0.0, q, p)
    nbrs = Neighborhood.build(q, 8.8)
    out = [FMOA(FMOAParams(), backend=b).redirect(state, WORLD, nbrs, p) for b in BACKENDS]
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert (np.linalg.norm(out[0][0] - p, axis=1) > 0).any()


def balance_point():
    """The point on the axis in front of the circle where the gamma pull and the beta repulsion
    cancel (bisection on the x-acceleration of an agent at rest)."""
    law = FMOA(FMOAParams(), backend="numpy")

    def ux(x):
        q = np.array([[x, 0.0]])
        state = SwarmState(0.0, q, np.zeros_like(q))
        nbrs = Neighborhood.build(q, law.r)
        return (law.control(state, WORLD, nbrs) + law.after_rule(state, WORLD, nbrs))[0, 0]

    lo, hi = 0.0, 4.0  # repulsion from 1.96 m on: ux(0) > 0 > ux(4)
    assert ux(lo) > 0 > ux(hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ux(mid) > 0 else (lo, mid)
    return lo


@pytest.mark.parametrize(
    ("stall", "beta", "reaches"),
    [("pull", "judged", True), ("literal", "judged", False), ("pull", "after", True),
     ("literal", "after", True)],
)  # fmt: skip
def test_the_stalled_agent_rests_only_with_the_literal_rule_judging_the_repulsion(
    stall, beta, reaches
):
    """At rest where the gamma pull and the repulsion cancel, on the axis through the circle's
    centre. With the repulsion inside the judged velocity (``beta = "judged"``) that velocity is
    zero: the literal rule rests there for good, the pull rule slides round. With the repulsion
    after the rule (the default) the rule judges the gamma pull, which points into the cone, so
    even the literal rule turns to the tangent and slides round."""
    q = np.array([[balance_point(), 0.0]])
    law = FMOA(FMOAParams(stall=stall, beta=beta), backend="numpy")
    cfg = SimConfig(dt=0.02, duration=60.0, record_every=50, stop_when_settled=False)
    traj = simulate(law, SwarmState(0.0, q, np.zeros_like(q)), WORLD, cfg)
    dist = np.linalg.norm(traj.q[-1, 0] - WORLD.target.position)
    assert traj.inside_steps.sum() == 0
    if reaches:
        assert dist < 0.5
    else:
        assert np.linalg.norm(traj.q[-1, 0] - q[0]) < 1e-6


def test_fmoa_damping_is_the_same_on_both_backends():
    if len(BACKENDS) < 2:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(2)
    q = rng.uniform(0, 30, (200, 2))
    state = SwarmState(0.0, q, np.zeros_like(q))
    nbrs = Neighborhood.build(q, 9.8)  # a superset, as the Verlet lists are
    w = [FMOA(FMOAParams(), backend=b).damping(state, WORLD, nbrs) for b in BACKENDS]
    np.testing.assert_allclose(w[0], w[1], rtol=1e-12, atol=0)
    assert w[0].max() > FMOAParams().c2_gamma  # some agents have neighbours


def test_work_magnitude_gives_no_speed_to_a_normal_push():
    """A push across the new direction (the repulsion of the obstacle being slid along) turns
    the agent but adds no speed; a push along it does."""
    from flocking.algorithms.fmoa_decision import Redirect, apply_magnitude

    before = np.array([[1.0, 0.0], [1.0, 0.0]])
    after = np.array([[1.0, 0.5], [1.3, 0.5]])  # normal push; normal and forward push
    red = Redirect(
        case=np.full(2, Case.C, dtype=np.int8),
        turned=np.ones(2, dtype=bool),
        direction=np.array([[1.0, 0.0], [1.0, 0.0]]),
        raw=np.zeros((2, 2)),
    )
    work = apply_magnitude(after, red, "work", 0.1, before)
    literal = apply_magnitude(after, red, "euclidean", 0.1, before)
    np.testing.assert_allclose(work, [[1.0, 0.0], [1.3, 0.0]])
    np.testing.assert_allclose(np.linalg.norm(literal, axis=1), np.linalg.norm(after, axis=1))
