"""Wall time of simulated formation flights: ``python benchmarks/bench_formation.py``.

Prints one row per case: the built-in scenario, the guidance law, simulated seconds, vehicles,
and the wall time of :func:`flocking.formation.run.run_formation` (physics at 1 kHz, the whole
mission: guidance, cascade, WSN estimates when on, metrics). The first case also pays numba's
compilation when the cache is cold; it is run once before timing.
"""

from __future__ import annotations

import time

from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.run import run_formation

CASES = [
    ("formation-same-height", ["simulation.duration=60"]),
    ("formation-same-height", ["simulation.duration=60", "guidance.law=direct"]),
    ("formation-obstacle", ["simulation.duration=60"]),
    ("formation-obstacle", ["simulation.duration=60", "localization.enabled=true"]),
]


def main() -> None:
    run_formation(load_formation("formation-same-height", ["simulation.duration=1"]))
    print("| scenario | overrides | vehicles | simulated [s] | wall [s] |")
    print("| --- | --- | ---: | ---: | ---: |")
    for name, overrides in CASES:
        scenario = load_formation(name, overrides)
        start = time.perf_counter()
        run_formation(scenario)
        wall = time.perf_counter() - start
        extra = ", ".join(o for o in overrides if not o.startswith("simulation.duration"))
        print(
            f"| {name} | {extra or '-'} | {scenario.vehicles.count} | "
            f"{scenario.simulation.duration:g} | {wall:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
