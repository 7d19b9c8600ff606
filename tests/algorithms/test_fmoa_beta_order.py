"""Where FMOA's beta repulsion acts (this project's reading, ``beta = "after"``): added after the
rule, no turn cancels it. Judged and turned with the rest (``beta = "judged"``), an agent in the
gap between two circles is turned back into the repulsion every step, sinks where it is
hundreds of m/s^2, and is thrown out when no case applies any more.

The start is agent 11 of ``flocking run dense-field --algorithm fmoa --seed 7`` at t = 104 s
(alone there: its nearest neighbour was 7 m away and leaving), with the three circles around it
and the layout's destination. Both backends.
"""

from __future__ import annotations

import numpy as np
import pytest

from flocking.algorithms import FMOA, FMOAParams
from flocking.core.compiled import numba_available
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

BACKENDS = ["numpy", "numba"] if numba_available() else ["numpy"]
CIRCLES = Obstacles.from_lists(2, [([119.3, -8.2], 2.6), ([112.9, 4.8], 3.9), ([131.7, -6.7], 2.4)])
WORLD = World(CIRCLES, Target(np.array([260.0, 40.0]), np.zeros(2)))
START = SwarmState(
    0.0, np.array([[113.68424027, -4.42653051]]), np.array([[-0.27969288, -0.56144049]])
)


def fly(beta: str, backend: str):
    law = FMOA(FMOAParams(beta=beta), backend=backend)
    cfg = SimConfig(dt=0.01, duration=15.0, record_every=1, stop_when_settled=False)
    traj = simulate(law, START, WORLD, cfg)
    speed = np.linalg.norm(traj.p[:, 0], axis=1)
    clearance = CIRCLES.clearance(traj.q[:, 0]).min()
    return speed.max(), clearance, traj


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_repulsion_after_the_rule_throws_no_agent(backend):
    peak_after, clear_after, traj = fly("after", backend)
    peak_judged, clear_judged, _ = fly("judged", backend)
    # judged: sinks to ~2.9 m from a surface and is thrown out at over 20 m/s
    assert peak_judged > 20.0
    assert clear_judged < 3.2
    # after: stays at the edge of the repulsion (d' = 4.2 m), no faster than it came
    assert peak_after < 2.0
    assert clear_after > 4.0
    assert traj.inside_steps.sum() == 0


@pytest.mark.parametrize("beta", ["after", "judged"])
def test_the_beta_order_is_the_same_on_both_backends(beta):
    if len(BACKENDS) < 2:
        pytest.skip("numba not installed")
    a, b = (fly(beta, be)[2] for be in BACKENDS)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-6)
