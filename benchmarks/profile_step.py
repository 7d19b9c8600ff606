"""Where a full FMOA step (obstacles, safety layer, implicit damping, the per-step monitors) spends
its time, at n = 100 and n = 100,000 (issue 23): cProfile over a :class:`Stepper` on the world of
``bench_step.py`` (a grid at 7 m with spheres through it).

Each size runs in its own process. The table groups the profile by the loop's parts (the law's
terms, FMOA's decision, the damping, the safety filter, the monitors, the neighbour lists) by
their cumulative time, and lists the functions with the largest own time.

Run: ``.venv/bin/python benchmarks/profile_step.py [--sizes 100,100000] [--out FILE]``;
writes docs/results/profile-step.md with the command, date and commit.
"""

from __future__ import annotations

import argparse
import cProfile
import datetime as dt
import json
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

from provenance import commit as git_commit

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

# (label, module file suffix, function name): cumulative time of each call site
PARTS = [
    ("whole step (Stepper.step)", "stepper.py", "step"),
    ("neighbour lists (cache.get, rebuilds included)", "neighborhood.py", "get"),
    ("  of which rebuilds (k-d tree, pairs, spheres)", "neighborhood.py", "candidate_spheres"),
    ("obstacle monitor", "stepper.py", "before_step:ObstacleMonitor"),
    ("collision monitor", "stepper.py", "before_step:CollisionMonitor"),
    ("motion monitor", "stepper.py", "before_step:MotionMonitor"),
    ("law.control (alpha, gamma)", "fmoa.py", "control"),
    ("law.damping (implicit step)", "fmoa.py", "damping"),
    ("law.redirect (FMOA's rule)", "fmoa.py", "redirect"),
    ("  formed test", "backend.py", "formed"),
    ("  danger pairs", "fmoa_geometry.py", "danger_pairs"),
    ("  judged velocities (stall)", "fmoa.py", "judged_velocities"),
    ("  decision kernel", "backend.py", "fmoa_decide"),
    ("  magnitude", "fmoa_decision.py", "apply_magnitude"),
    ("law.after_rule (beta)", "fmoa.py", "after_rule"),
    ("safety filter", "safety.py", "__call__"),
    ("  screen (might_bind)", "safety.py", "might_bind"),
    ("  candidates/projection (binding steps)", "safety.py", "candidates"),
]


def worker(n: int, steps: int) -> dict:
    import numpy as np

    from bench_step import make_law, make_world
    from flocking.engine.simulation import SimConfig, default_plant
    from flocking.engine.stepper import Stepper

    state, world = make_world(n, "obstacles")
    law = make_law("fmoa", None)
    plant = default_plant(SimConfig(dt=0.01))
    st = Stepper(law, plant, world, state, 0.01)
    for _ in range(3):
        st.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        st.step()
    plain_ms = 1e3 * (time.perf_counter() - t0) / steps
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        st.step()
    prof.disable()
    stats = pstats.Stats(prof)
    rows = {}
    own = []
    for (file, _line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        own.append((tt, f"{os.path.basename(file)}:{func}", nc))
        rows.setdefault((os.path.basename(file), func), []).append((ct, file, _line))
    total_ct = max(ct for (_, ct) in [(0, 0.0)] + [(0, v[0][0]) for v in rows.values()])
    parts = []
    for label, base, func in PARTS:
        name, _, cls = func.partition(":")
        cands = rows.get((base, name), [])
        if cls:
            # the monitors share a method name: pick by source line order of the classes
            src = Path(cands[0][1]).read_text().splitlines() if cands else []
            def_line = next(
                (k + 1 for k, s in enumerate(src) if s.startswith(f"class {cls}")), None
            )
            cands = [c for c in cands if def_line is not None and c[2] > def_line]
            cands = sorted(cands, key=lambda c: c[2])[:1]
        ct = sum(c[0] for c in cands)
        parts.append((label, 1e3 * ct / steps))
    own.sort(reverse=True)
    del total_ct
    return {
        "n": n,
        "steps": steps,
        "plain_ms": plain_ms,
        "parts": parts,
        "own": [(1e3 * tt / steps, name, nc // steps) for tt, name, nc in own[:15]],
        "near": float(np.mean(st.labels != 0)) if st.labels is not None else 0.0,
        "rebuilds": st.cache.rebuilds,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="100,100000")
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs", "results", "profile-step.md"))
    ap.add_argument("--worker", nargs=2, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return 0
    commit = git_commit()
    load = os.getloadavg()
    lines = [
        "# Where a full FMOA step spends its time",
        "",
        f"Measured {dt.date.today().isoformat()} at commit `{commit}`, load average "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 cores, shared: absolute times are "
        "noisy, the shares are what this page is for).",
        "",
        "    " + " ".join(["python benchmarks/profile_step.py", *(argv or sys.argv[1:])]),
        "",
        "The world of `bench_step.py` (grid at 7 m, spheres R = 3 m on a 56 m lattice), FMOA, "
        "safety on, implicit damping, dt = 0.01 s, through `Stepper.step` with its monitors, "
        "numba backend, the previous (Python) loop. cProfile adds its own overhead per call, "
        "so the profiled step is slower than the plain one; the ratio of the parts is the point.",
        "",
    ]
    for n in [int(s) for s in args.sizes.split(",")]:
        steps = 400 if n <= 1000 else 20
        out = subprocess.run(
            [sys.executable, os.path.abspath(__file__), "--worker", str(n), str(steps)],
            capture_output=True,
            text=True,
        )
        if out.returncode:
            sys.stderr.write(out.stderr)
            return 1
        r = json.loads(out.stdout.strip().splitlines()[-1])
        whole = r["parts"][0][1]
        lines += [
            f"## n = {n:,}",
            "",
            f"Plain step (no profiler): {r['plain_ms']:.4g} ms; {r['steps']} profiled steps; "
            f"{r['near']:.0%} of the agents with a label (formed or a case) at the end.",
            "",
            "| part | ms / step (profiled) | share of the step |",
            "|---|---:|---:|",
        ]
        for label, ms in r["parts"]:
            lines.append(f"| {label} | {ms:.4g} | {ms / whole:.0%} |")
        lines += ["", "Largest own times:", "", "| function | ms / step | calls / step |"]
        lines.append("|---|---:|---:|")
        for ms, name, calls in r["own"]:
            lines.append(f"| `{name}` | {ms:.4g} | {calls} |")
        lines.append("")
    text = "\n".join(lines)
    with open(args.out, "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
