"""Compressed starts: do agents collide? ``python benchmarks/compressed_starts.py OUT.md``.

The issue-10 check: 100 agents at 3 m separation in a 40 x 40 m box and 200 in 60 x 60 m (2D,
the ``paper`` scenario's obstacles and destination), and in 3D 100 agents in a 20 m cube and
200 in a 25 m cube (at least the 2D boxes' density; no obstacles, destination 250 m away), 10
seeds each, both laws, ``DURATION`` seconds. Prints and writes a Markdown table of collision
steps, minimum distance and peak speed, per setting (and, for contrast, ``SEEDS_OFF`` seeds with
the safety layer off); a seed whose start does not place is
replaced by the next one that does (and listed).
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor

from flocking.scenarios import ScenarioError, load_scenario

DURATION = 30.0
SEEDS = 10
SEEDS_OFF = 2  # the literal laws, for contrast
LAWS = ("fmoa", "olfati-saber")
SETTINGS = {
    "2D 100 in 40x40": ["agents.region=[[0.0,0.0],[40.0,40.0]]", "agents.count=100"],
    "2D 200 in 60x60": ["agents.region=[[0.0,0.0],[60.0,60.0]]", "agents.count=200"],
    "3D 100 in 20^3": [
        "dim=3", "agents.region=[[0.0,0.0,0.0],[20.0,20.0,20.0]]", "agents.count=100",
        "agents.velocity=[0.0,0.0,0.0]", "target.position=[250.0,10.0,10.0]",
        "target.velocity=[0.0,0.0,0.0]", "obstacles.spheres=[]",
    ],
    "3D 200 in 25^3": [
        "dim=3", "agents.region=[[0.0,0.0,0.0],[25.0,25.0,25.0]]", "agents.count=200",
        "agents.velocity=[0.0,0.0,0.0]", "target.position=[250.0,12.5,12.5]",
        "target.velocity=[0.0,0.0,0.0]", "obstacles.spheres=[]",
    ],
}  # fmt: skip


def one(args):
    from flocking.runs.runner import run_scenario

    setting, law, seed, safety = args
    sets = [*SETTINGS[setting], f"simulation.duration={DURATION}", f'simulation.safety="{safety}"']
    for s in range(seed, seed + 1000, 100):
        try:
            scen = load_scenario("paper", sets, algorithm=law, seed=s)
            m = run_scenario(scen).metrics
        except ScenarioError:
            continue
        return setting, law, seed, s, safety, m
    return setting, law, seed, None, safety, None


def main(out: str, safety_modes=("on", "off"), workers: int = 1) -> None:
    jobs = [
        (setting, law, seed, safety)
        for safety in safety_modes
        for setting in SETTINGS
        for law in LAWS
        for seed in range(SEEDS if safety == "on" else SEEDS_OFF)
    ]
    t0 = time.time()
    rows = {}
    with ProcessPoolExecutor(workers) as ex:
        for setting, law, seed, used, safety, m in ex.map(one, jobs):
            rows.setdefault((safety, setting, law), []).append((seed, used, m))
            print(setting, law, seed, used, safety, m and m["collision_steps"], flush=True)
    lines = [
        f"Compressed starts, {DURATION:g} s each, seeds 0-{SEEDS - 1} (safety off: "
        f"0-{SEEDS_OFF - 1}) "
        f"(wall time {time.time() - t0:.0f} s): `python benchmarks/compressed_starts.py`.",
        "",
        "| safety | start | law | runs | collision steps (sum) | runs with a collision | "
        "min distance [m] | peak speed [m/s] | agent-steps inside | seeds replaced |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for (safety, setting, law), rs in rows.items():
        ms = [m for _, _, m in rs if m is not None]
        replaced = [f"{s}->{u}" for s, u, _ in rs if u != s]
        lines.append(
            f"| {safety} | {setting} | {law} | {len(ms)} | "
            f"{sum(m['collision_steps'] for m in ms)} | "
            f"{sum(m['collision_steps'] > 0 for m in ms)} | "
            f"{min(m['min_distance'] for m in ms):.4f} | "
            f"{max(m['peak_speed'] for m in ms):.2f} | "
            f"{sum(m['agent_steps_inside'] for m in ms)} | {', '.join(replaced) or '-'} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    with open(out, "w") as fh:
        fh.write(text)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "compressed-starts.md")
