"""Regenerate the golden trajectories in this folder: ``python tests/golden/make_golden.py``.

The golden arrays pin the exact numerical results of two tiny runs (6 agents, one obstacle, a
static destination, 200 steps of 0.02 s), one per algorithm, so that an unintended change of
results anywhere in the control laws or the integrator is caught by
``tests/test_simulation_behaviour.py::test_golden_trajectory``.

Re-run this script ONLY when a change of results is intended (a fix of a law, a new reading of
the paper), and say so in the change's description; never to make a failing test pass without
knowing why the numbers moved. Every parameter is given explicitly here, so that tuning the
package's defaults does not move the golden runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flocking.algorithms import FMOA, FMOAParams, OlfatiSaber, OlfatiSaberParams
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.trajectory import Trajectory
from flocking.model.world import SwarmState, Target, World

HERE = Path(__file__).resolve().parent

SHAPES = {
    "d": 7.0, "r": 8.8, "eps": 0.1, "a": 5.0, "b": 5.0, "h_alpha": 0.2, "h_beta": 0.9,
    "d_prime": 4.2, "r_prime": 5.04,
    "c1_alpha": 5.0, "c2_alpha": 2.0 * 5.0**0.5,
    "c1_beta": 100.0, "c2_beta": 20.0,
    "c1_gamma": 10.0, "c2_gamma": 2.0 * 10.0**0.5,
}  # fmt: skip
FMOA_EXTRA = {
    "r_safe": 2.0, "delta_d": 1.0, "delta_v": 0.5, "magnitude": "euclidean", "stall": "literal",
    "beta": "judged",
}  # fmt: skip

Q0 = np.array([[0.0, 0.0], [7.0, 0.3], [3.4, 6.1], [-3.6, 5.9], [-0.2, -7.1], [6.6, -6.8]])
P0 = np.array([[1.0, 0.1], [0.8, -0.2], [1.2, 0.0], [0.9, 0.3], [1.1, -0.1], [0.7, 0.2]])
WORLD = World(
    Obstacles.from_lists(2, [([16.0, 1.0], 3.0)]),
    Target(np.array([45.0, 0.0]), np.zeros(2)),
)
CONFIG = SimConfig(
    dt=0.02,
    duration=4.0,
    record_every=1,
    stop_when_settled=False,
    integrator="explicit",
    safety="off",
)


def golden_laws(backend: str | None = None) -> dict:
    return {
        "olfati-saber": OlfatiSaber(OlfatiSaberParams(**SHAPES), backend=backend),
        "fmoa": FMOA(FMOAParams(**SHAPES, **FMOA_EXTRA), backend=backend),
    }


def run(name: str, backend: str | None = None) -> Trajectory:
    law = golden_laws(backend)[name]
    return simulate(law, SwarmState(0.0, Q0.copy(), P0.copy()), WORLD, CONFIG)


def arrays(traj: Trajectory) -> dict[str, np.ndarray]:
    out = {"t": traj.t, "q": traj.q, "p": traj.p, "path": traj.path}
    if traj.case is not None:
        out["case"] = traj.case
    return out


def golden_path(name: str) -> Path:
    return HERE / f"{name}.npz"


def main() -> None:
    for name in golden_laws():
        np.savez(golden_path(name), **arrays(run(name)))
        print(f"wrote {golden_path(name)}")


if __name__ == "__main__":
    main()
