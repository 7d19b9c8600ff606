"""The implicit-damping integrator (the default): no blow-up in a crowd where explicit Euler's
stability limit ``w dt < 2`` is crossed."""

from __future__ import annotations

import numpy as np

from flocking.algorithms import make_law
from flocking.core.neighborhood import Neighborhood
from flocking.engine.plant import DoubleIntegrator
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.world import SwarmState, World


def crowd_run(integrator):
    rng = np.random.default_rng(0)
    q = rng.uniform(0, 8, (60, 2))
    p = rng.uniform(-1, 1, q.shape)
    cfg = SimConfig(dt=0.01, duration=2.0, record_every=10, stop_when_settled=False,
                    safety="off", integrator=integrator)  # fmt: skip
    law = make_law("olfati-saber-alpha")
    w = law.damping(SwarmState(0.0, q, p), World(), Neighborhood.build(q, law.r))
    return w, simulate(law, SwarmState(0.0, q, p), World(), cfg)


def test_explicit_euler_blows_up_where_implicit_does_not():
    w, explicit = crowd_run("explicit")
    _, implicit = crowd_run("implicit-damping")
    assert w.max() * 0.01 > 2  # beyond explicit Euler's limit
    assert explicit.step_stats["peak_speed"] > 5 * implicit.step_stats["peak_speed"]


def test_implicit_consensus_step_is_a_convex_combination():
    """Velocity consensus alone (no position terms): every new velocity lies in the convex hull
    of the old ones, so the largest speed never grows, at any neighbour count."""
    rng = np.random.default_rng(1)
    q = rng.uniform(0, 3, (80, 2))  # about 80 neighbours each
    p = rng.uniform(-1, 1, q.shape)
    law = make_law("olfati-saber-alpha", {"c1_alpha": 0.0, "c2_alpha": 2 * 8**0.5})
    plant = DoubleIntegrator(integrator="implicit-damping")
    nbrs = Neighborhood.build(q, law.r)
    state = SwarmState(0.0, q, p)
    for _ in range(20):
        nxt, _ = plant.advance(state, law, World(), nbrs, 0.05, state.t + 0.05)
        assert np.linalg.norm(nxt.p, axis=1).max() <= np.linalg.norm(state.p, axis=1).max() + 1e-12
        state = SwarmState(nxt.t, q, nxt.p)  # positions held: the pure consensus map
    explicit = DoubleIntegrator(integrator="explicit")
    blown, _ = explicit.advance(SwarmState(0.0, q, p), law, World(), nbrs, 0.05, 0.05)
    assert np.linalg.norm(blown.p, axis=1).max() > np.linalg.norm(p, axis=1).max()
