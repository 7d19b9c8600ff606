"""The speed table of issue 23: a full step (obstacles, safety layer, implicit damping, the
per-step monitors) with the compiled loop, with the previous (Python) loop, and a plain numpy +
cKDTree step, at n = 100 ... 1,000,000, in the same run.

One process per row (so that sizes do not pollute each other's memory), on the world of
``bench_step.py`` (a grid at 7 m, spheres R = 3 m through it). Rows:

- ``compiled``: :class:`flocking.engine.compiled_loop.CompiledLoop` driving a
  :class:`~flocking.engine.stepper.Stepper` (numba backend), as ``simulate`` does;
- ``python``: ``Stepper.step()`` on the numba backend (the loop before issue 23);
- ``numpy+kdtree``: the numpy backend, a fresh ``cKDTree`` neighbourhood every step, explicit
  Euler, no safety layer and no monitors (the plain vectorised step).

Run: ``.venv/bin/python benchmarks/bench_speed.py [--sizes 100,1000,...] [--laws fmoa,...]
[--loops compiled,python,numpy+kdtree] [--out docs/results/speed-loop.md]``. Writes the table
with the command, date, commit and the load average at the start and the end.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import resource
import subprocess
import sys
import time

from provenance import commit, load

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

SIZES = (100, 1_000, 10_000, 100_000, 1_000_000)
LOOPS = ("compiled", "python", "numpy+kdtree")
TARGETS_MS = {(100, "fmoa"): 0.02, (1_000_000, "fmoa"): 100.0, (1_000_000, "olfati-saber"): 70.0}
MEMORY_TARGET_MB = 1024.0


def steps_for(n: int, loop: str) -> int:
    """Steps timed: enough for a few Verlet rebuilds; the same for both loops from 100,000 on
    (a rebuild there costs many steps, so the windows must contain alike shares of them)."""
    if n >= 100_000:
        return {100_000: 30}.get(n, 10)
    base = {100: 3000, 1_000: 600, 10_000: 60}.get(n, 60)
    return base if loop == "compiled" else max(3, base // 3)


def worker(n: int, law_name: str, loop: str, steps: int) -> dict:
    import numpy as np

    from bench_step import make_law, make_world
    from flocking.core.neighborhood import Neighborhood
    from flocking.engine.compiled_loop import CompiledLoop
    from flocking.engine.simulation import SimConfig, default_plant, step
    from flocking.engine.stepper import Stepper

    state, world = make_world(n, "obstacles")
    if loop == "numpy+kdtree":
        law = make_law(law_name, "numpy")
        for _ in range(2):
            state, _ = step(law, state, world, 0.01, nbrs=Neighborhood.build(state.q, law.r))
        t0 = time.perf_counter()
        for _ in range(steps):
            state, _ = step(law, state, world, 0.01, nbrs=Neighborhood.build(state.q, law.r))
        elapsed = time.perf_counter() - t0
        rebuilds = steps
    else:
        law = make_law(law_name, "numba")
        st = Stepper(law, default_plant(SimConfig(dt=0.01)), world, state, 0.01)
        if loop == "compiled":
            cl = CompiledLoop(st)
            cl.advance(3)  # numba loads its cache
            r0 = st.cache.rebuilds
            t0 = time.perf_counter()
            cl.advance(steps)
        else:
            for _ in range(3):
                st.step()
            r0 = st.cache.rebuilds
            t0 = time.perf_counter()
            for _ in range(steps):
                st.step()
        elapsed = time.perf_counter() - t0
        rebuilds = st.cache.rebuilds - r0
        state = st.state
    assert np.isfinite(state.q).all()
    return {
        "n": n,
        "law": law_name,
        "loop": loop,
        "steps": steps,
        "ms": 1e3 * elapsed / steps,
        "rebuilds": rebuilds,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def spawn(n: int, law: str, loop: str, steps: int) -> dict | None:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", str(n), law, loop, str(steps)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        sys.stderr.write(out.stderr[-2000:])
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def versions() -> str:
    import numba
    import numpy
    import scipy

    return (
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {numpy.__version__}, scipy {scipy.__version__}, numba {numba.__version__}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)))
    ap.add_argument("--laws", default="fmoa,olfati-saber")
    ap.add_argument("--loops", default=",".join(LOOPS))
    ap.add_argument("--out", default=os.path.join(HERE, "..", "docs", "results", "speed-loop.md"))
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        n, law, loop, steps = args.worker
        print(json.dumps(worker(int(n), law, loop, int(steps))))
        return 0
    start, busiest = load(), os.getloadavg()[0]
    when = dt.datetime.now().isoformat(timespec="minutes")
    rows = []
    for n in [int(s) for s in args.sizes.split(",")]:
        for law in args.laws.split(","):
            for loop in args.loops.split(","):
                r = spawn(n, law, loop, steps_for(n, loop))
                if r is not None:
                    rows.append(r)
                    print(json.dumps(r), flush=True)
    end, busiest = load(), max(busiest, os.getloadavg()[0])
    quiet = busiest < 2.5  # two cores: above that, the rows waited for a core
    ms = {(r["n"], r["law"], r["loop"]): r["ms"] for r in rows}
    lines = [
        "# Per-step speed: the compiled loop, the previous loop, a plain numpy + cKDTree step",
        "",
        f"Measured {when} at commit `{commit()}`; {versions()}. Load average at the start: "
        f"{start}; at the end: {end}. "
        + (
            "The machine was quiet (a one-minute load below 2.5 at both ends)."
            if quiet
            else "**The machine was shared with other sessions: with a load far above 2 every "
            "figure here is inflated, and the targets must be judged on a quiet machine (re-run "
            "the command below).**"
        ),
        "",
        "    " + " ".join(["python benchmarks/bench_speed.py", *(argv or sys.argv[1:])]),
        "",
        "The world of `bench_step.py` (grid at 7 m, spheres R = 3 m on a 56 m lattice); dt = "
        "0.01 s; `compiled` and `python`: safety on, implicit damping, the per-step monitors, "
        "Verlet skin 1 m (rebuilds included); `numpy+kdtree`: numpy backend, a new cKDTree every "
        "step, explicit Euler, no safety layer, no monitors. Peak MB: the resident peak of the "
        "row's process.",
        "",
        "| n | law | loop | ms / step | us / agent / step | vs python | steps (rebuilds) | "
        "peak MB |",
        "|---:|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        base = ms.get((r["n"], r["law"], "python"))
        ratio = f"{base / r['ms']:.1f}x" if base else ""
        lines.append(
            f"| {r['n']:,} | {r['law']} | {r['loop']} | {r['ms']:.4g} | "
            f"{1e3 * r['ms'] / r['n']:.3g} | {ratio} | {r['steps']} ({r['rebuilds']}) | "
            f"{r['peak_mb']:.0f} |"
        )
    lines += ["", "Targets (issue 23, compiled loop):", ""]
    for (n, law), target in TARGETS_MS.items():
        got = ms.get((n, law, "compiled"))
        verdict = "not measured" if got is None else ("met" if got <= target else "NOT met")
        shown = "" if got is None else f": {got:.4g} ms"
        lines.append(f"- n = {n:,}, {law}: at most {target:g} ms/step{shown} ({verdict})")
    per_agent = {
        r["n"]: 1e3 * r["ms"] / r["n"]
        for r in rows
        if r["loop"] == "compiled" and r["law"] == "fmoa" and r["n"] >= 1000
    }
    if len(per_agent) > 1:
        spread = max(per_agent.values()) / min(per_agent.values())
        lines.append(
            f"- cost per agent (fmoa, compiled) from n = 1,000 up within 1.5x: {spread:.2f}x "
            f"({'met' if spread <= 1.5 else 'NOT met'})"
        )
    big = [r for r in rows if r["n"] == 1_000_000 and r["loop"] == "compiled"]
    for r in big:
        verdict = "met" if r["peak_mb"] <= MEMORY_TARGET_MB else "NOT met"
        lines.append(
            f"- n = 1,000,000, {r['law']}: at most 1 GB: {r['peak_mb']:.0f} MB ({verdict})"
        )
    text = "\n".join(lines) + "\n"
    with open(args.out, "w") as f:
        f.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
