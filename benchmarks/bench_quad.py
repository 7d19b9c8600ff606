"""Benchmark of the quadrotor plant (issue 11): wall time of closed-loop flights.

Two cases, each a fleet of Iris vehicles under the PX4 cascade (physics RK4 at 1 kHz, rate loop
500 Hz, attitude 250 Hz, position/velocity 50 Hz), flying from a grid to a shifted grid, driven
the way a simulation loop drives a plant: ``advance(state, setpoint, 0.1 s)`` repeatedly.

- 6 vehicles x 60 s simulated (target <= 10 s wall on 2 cores);
- 100 vehicles x 10 s simulated (target <= 30 s).

Each case runs for each available physics backend (numba kernel, numpy reference). The numba
kernel is compiled (or loaded from its cache) before timing.

Run: ``.venv/bin/python benchmarks/bench_quad.py [--backends numba,numpy] [--quick]``.
Prints a Markdown table with the date.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import time

import numpy as np

CASES = ((6, 60.0, 10.0), (100, 10.0, 30.0))  # (vehicles, simulated seconds, target wall [s])
CHUNK = 0.1  # [s] simulated per advance() call


def run_case(n: int, seconds: float, backend: str) -> tuple[float, float]:
    """Wall time [s] of one flight, and the final mean distance to the targets [m]."""
    from flocking.quad.fleet import QuadFleet
    from flocking.quad.params import IRIS
    from flocking.quad.setpoint import Setpoint

    side = int(np.ceil(np.sqrt(n)))
    grid = np.array([[i % side, i // side, 1.0] for i in range(n)], dtype=float) * [2.0, 2.0, 1.0]
    fleet = QuadFleet(IRIS, backend=backend)
    state = fleet.hover(grid)
    sp = Setpoint(position=grid + [1.0, -0.5, 0.5], yaw=np.zeros(n))
    fleet.advance(state, sp, 0.01)  # warm-up: compile / load kernels
    t0 = time.perf_counter()
    for _ in range(round(seconds / CHUNK)):
        state = fleet.advance(state, sp, CHUNK)
    wall = time.perf_counter() - t0
    return wall, float(np.mean(np.linalg.norm(state.q - sp.position, axis=1)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", default=None, help="comma list (default: all available)")
    parser.add_argument("--quick", action="store_true", help="a tenth of the simulated time")
    args = parser.parse_args()
    from flocking.core.compiled import numba_available

    backends = (
        args.backends.split(",")
        if args.backends
        else (["numba", "numpy"] if numba_available() else ["numpy"])
    )
    print(
        f"# bench_quad {dt.date.today().isoformat()} ({platform.processor() or platform.machine()}"
        f", {os.cpu_count()} cpus, python {platform.python_version()})\n"
    )
    print(
        "| vehicles | simulated [s] | backend | wall [s] | wall / simulated | target [s] "
        "| final error [m] |"
    )
    print("|---:|---:|---|---:|---:|---:|---:|")
    for n, seconds, target in CASES:
        sim = seconds / 10 if args.quick else seconds
        for backend in backends:
            wall, err = run_case(n, sim, backend)
            scaled_target = target * sim / seconds
            verdict = "ok" if wall <= scaled_target else "OVER"
            print(
                f"| {n} | {sim:g} | {backend} | {wall:.2f} | {wall / sim:.3f} "
                f"| {scaled_target:g} ({verdict}) | {err:.4f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
