"""The quadrotor cascade's 1 m step responses (the README's table):
``python benchmarks/quad_step_responses.py``.

Each preset hovers at 2 m and is given a 1 m position step, horizontal (x) then vertical (z),
under its gain set; the figures are those of :func:`flocking.quad.step_response.step_response`
(overshoot, 10-90 % rise, 5 % settling) and the largest off-axis excursion.
"""

from __future__ import annotations

import numpy as np

from flocking.quad.fleet import QuadFleet
from flocking.quad.gains import PX4_DEFAULTS, arducopter_gains
from flocking.quad.params import CF2X, IRIS
from flocking.quad.setpoint import Setpoint
from flocking.quad.step_response import step_response
from flocking.quad.tuning import gains_for

DURATION = 10.0  # [s]
CHUNK = 0.01  # [s] between samples


def fly_step(params, gains, axis: int):
    fleet = QuadFleet(params, gains)
    start = np.array([[0.0, 0.0, 2.0]])
    state = fleet.hover(start)
    goal = start.copy()
    goal[0, axis] += 1.0
    ts, ys = [0.0], [state.q[0].copy()]
    for _ in range(int(DURATION / CHUNK)):
        state = fleet.advance(state, Setpoint(position=goal), CHUNK)
        ts.append(state.t)
        ys.append(state.q[0].copy())
    y = np.array(ys)
    fig = step_response(np.array(ts), y[:, axis], start[0, axis], goal[0, axis])
    others = [a for a in range(3) if a != axis]
    off = float(np.abs(y[:, others] - start[0, others]).max())
    return fig, off


def main() -> None:
    cases = [
        ("Iris, PX4 defaults", IRIS, PX4_DEFAULTS),
        ("CF2X, gains_for(CF2X)", CF2X, gains_for(CF2X)),
        ("Iris, ArduCopter set", IRIS, arducopter_gains()),
    ]
    print("| vehicle, gains | axis | overshoot | rise 10-90% [s] | settle 5% [s] | off-axis [cm] |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for label, params, gains in cases:
        for axis, name in ((0, "horizontal"), (2, "vertical")):
            fig, off = fly_step(params, gains, axis)
            print(
                f"| {label} | {name} | {100 * fig.overshoot:.1f}% | {fig.rise_time:.2f} | "
                f"{fig.settling_time:.2f} | {100 * off:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
