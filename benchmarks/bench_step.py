"""Benchmark of one simulation step at n = 100 ... 1,000,000 agents (issue 5).

For each size, each law (Olfati-Saber, FMOA) and each world, a fresh subprocess (so that sizes do
not pollute each other's memory) builds a flock on a grid at the lattice distance (7 m), steps it
with :func:`flocking.engine.simulation.step` and the Verlet lists the simulation loop uses, and
prints
the mean time per step over a window long enough to contain the lists' rebuilds at their natural
rate, and the process's peak resident memory. A full step is every term of the law, FMOA's
redirect and the integration; recording is off. Worlds:

- ``free``: one obstacle far away (no agent detects it);
- ``obstacles``: spheres (R = 3 m) scattered through the flock on a 56 m lattice, so that about a
  fifth of the agents detect one (FMOA's redirect and Olfati-Saber's beta term both act).

Next to them, up to 10,000 agents, a plain dense-numpy reference step (all n x n pairs of the same
alpha/beta/gamma law, in row blocks) is timed, and its accelerations checked against the fast
step's. Whole runs of :func:`flocking.engine.simulation.simulate` are timed for n = 100 and 1,000.

Run: ``.venv/bin/python benchmarks/bench_step.py [--sizes 100,1000] [--steps N] [--no-runs]
[--safety on|off] [--integrator implicit-damping|explicit]`` (``make bench``; the defaults are the
loop's: the safety layer on, implicit damping). Prints a Markdown table with the date.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np

SIZES = (100, 1_000, 10_000, 100_000, 1_000_000)
DENSE_MAX = 10_000
SPACING = 7.0  # [m] grid spacing = lattice distance d
OBSTACLE_EVERY = 8  # obstacle lattice: every 8th grid site (56 m)
OBSTACLE_RADIUS = 3.0  # [m]
TARGETS_MS = {100: 0.2, 100_000: 100.0, 1_000_000: 1500.0}
MEMORY_TARGET_MB = 4096.0


def default_steps(n: int) -> int:
    """Steps timed per size: about 2 s of work, and at least 60 (a couple of list rebuilds)."""
    return {100: 3000, 1_000: 1000, 10_000: 200, 100_000: 60}.get(n, 60)


# --- the benchmark world -------------------------------------------------------------------------


def make_world(n: int, world: str, dim: int = 2):
    """Agents on a grid of spacing 7 m (n, dim) and the world; returns (state, world)."""
    from flocking.model.obstacles import Obstacles
    from flocking.model.world import SwarmState, Target, World

    rng = np.random.default_rng(0)
    if world == "obstacles":
        side = math.ceil(math.sqrt(n * OBSTACLE_EVERY**2 / (OBSTACLE_EVERY**2 - 1))) + 1
    else:
        side = math.ceil(math.sqrt(n))
    ix, iy = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    site = (ix % OBSTACLE_EVERY == OBSTACLE_EVERY // 2) & (
        iy % OBSTACLE_EVERY == OBSTACLE_EVERY // 2
    )
    if world == "obstacles":
        centers = np.stack([ix[site], iy[site]], axis=1) * SPACING
        keep = ~site
        ix, iy = ix[keep], iy[keep]
    else:
        centers = np.array([[-1e4, -1e4]])
    q = np.stack([ix, iy], axis=1)[:n] * SPACING + rng.uniform(-0.3, 0.3, size=(n, 2))
    p = np.tile([1.0, 0.3], (n, 1)) + rng.uniform(-0.2, 0.2, size=(n, 2))
    extent = q.max(axis=0)
    centers = (
        centers[(centers <= extent + SPACING).all(axis=1)] if world == "obstacles" else centers
    )
    obstacles = Obstacles(
        centers.astype(float), np.full(len(centers), OBSTACLE_RADIUS), np.zeros((0, dim)),
        np.zeros((0, dim)),
    )  # fmt: skip
    target = Target(np.array([extent[0] + 500.0, 0.5 * extent[1]]), np.zeros(2))
    return SwarmState(0.0, q, p), World(obstacles, target)


def make_law(name: str, backend: str | None):
    from flocking.algorithms import FMOA, OlfatiSaber

    return OlfatiSaber(backend=backend) if name == "olfati-saber" else FMOA(backend=backend)


# --- the dense reference -------------------------------------------------------------------------


def dense_control(q, p, world, prm, block: int = 1000):
    """Olfati-Saber's ``u_alpha + u_beta + u_gamma`` over all n x n pairs (row blocks), plain numpy.

    Same formulas as :mod:`flocking.algorithms.terms`, without any neighbour search.
    """
    n, dim = q.shape
    eps, h, a, b = prm.eps, prm.h_alpha, prm.a, prm.b
    r_a, d_a, d_b = prm.r_alpha, prm.d_alpha, prm.d_beta
    c = abs(a - b) / math.sqrt(4 * a * b)

    def bump(z, hh):
        out = np.where((z >= 0) & (z < hh), 1.0, 0.0)
        mid = (z >= hh) & (z <= 1.0)
        return np.where(mid, 0.5 * (1 + np.cos(np.pi * (z - hh) / (1 - hh))), out)

    def s1(x):
        return x / np.sqrt(1 + x * x)

    u = np.zeros((n, dim))
    for s in range(0, n, block):
        diff = q[None, :, :] - q[s : s + block, None, :]  # q_j - q_i, (b, n, dim)
        root = np.sqrt(1 + eps * np.einsum("ijk,ijk->ij", diff, diff))
        z = (root - 1) / eps
        rho = bump(z / r_a, h)
        phi = 0.5 * ((a + b) * s1(z - d_a + c) + (a - b))
        u[s : s + block] = prm.c1_alpha * np.einsum("ij,ijk->ik", rho * phi / root, diff)
        u[s : s + block] += prm.c2_alpha * np.einsum(
            "ij,ijk->ik", rho, p[None, :, :] - p[s : s + block, None, :]
        )
    obs = world.obstacles
    y, R = obs.centers, obs.radii
    qi = q[:, None, :]
    dist = np.linalg.norm(qi - y[None], axis=2)  # (n, m)
    near = dist - R[None] < prm.r_prime
    mu = R[None] / dist
    av = (qi - y[None]) / dist[..., None]
    q_hat = mu[..., None] * qi + (1 - mu)[..., None] * y[None]
    p_hat = mu[..., None] * (p[:, None] - av * np.einsum("imk,ik->im", av, p)[..., None])
    dq = q_hat - qi
    root = np.sqrt(1 + eps * np.einsum("imk,imk->im", dq, dq))
    z = (root - 1) / eps
    rho = bump(z / d_b, prm.h_beta) * near
    u += prm.c1_beta * np.einsum("im,imk->ik", rho * (s1(z - d_b) - 1) / root, dq)
    u += prm.c2_beta * np.einsum("im,imk->ik", rho, p_hat - p[:, None])
    q_r, p_r = world.target.at(0.0)
    u += -prm.c1_gamma * s1_vec(q - q_r) - prm.c2_gamma * (p - p_r)
    return u


def s1_vec(x):
    return x / np.sqrt(1 + np.einsum("ij,ij->i", x, x))[:, None]


# --- workers (one per subprocess) ----------------------------------------------------------------


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def loop_config(safety: str, integrator: str):
    from flocking.engine.simulation import SimConfig

    return SimConfig(dt=0.01, safety=safety, integrator=integrator)


def worker_step(
    n: int,
    algorithm: str,
    world_name: str,
    steps: int,
    backend: str | None,
    safety: str = "on",
    integrator: str = "implicit-damping",
) -> dict:
    from flocking.core.compiled import resolve_backend
    from flocking.engine.simulation import default_plant, make_cache, step

    state, world = make_world(n, world_name)
    law = make_law(algorithm, backend)
    cache = make_cache(law, world)
    plant = default_plant(loop_config(safety, integrator))
    for _ in range(3):  # warm-up: numba's first call loads its cache
        state, _ = step(law, state, world, 0.01, cache=cache, plant=plant)
    rebuilds0 = cache.rebuilds
    t0 = time.perf_counter()
    case = None
    for _ in range(steps):
        state, case = step(law, state, world, 0.01, cache=cache, plant=plant)
    elapsed = time.perf_counter() - t0
    detecting = float("nan")
    if case is not None:
        detecting = float(np.mean(case != 0))
    nbrs = cache.get(state.q, world.obstacles.centers, world.obstacles.radii)
    from flocking.model.obstacles import near_clearance

    share = float(np.mean(near_clearance(state.q, world.obstacles, law.r + 2.0, nbrs=nbrs) < 1e9))
    return {
        "kind": "step",
        "n": n,
        "algorithm": algorithm,
        "world": world_name,
        "backend": resolve_backend(backend),
        "ms": 1e3 * elapsed / steps,
        "steps": steps,
        "rebuilds": cache.rebuilds - rebuilds0,
        "near_obstacle": share,
        "case_share": detecting,
        "peak_mb": peak_rss_mb(),
    }


def worker_dense(n: int, steps: int) -> dict:
    from flocking.algorithms import OlfatiSaber
    from flocking.core.neighborhood import Neighborhood

    state, world = make_world(n, "obstacles")
    law = OlfatiSaber(backend="numpy")
    u_ref = dense_control(state.q, state.p, world, law.params)
    u_fast = law.control(state, world, Neighborhood.build(state.q, law.r))
    err = float(np.max(np.abs(u_ref - u_fast)))
    t0 = time.perf_counter()
    for _ in range(steps):
        u = dense_control(state.q, state.p, world, law.params)
        p = state.p + u * 0.01
        _ = state.q + p * 0.01
    elapsed = time.perf_counter() - t0
    return {
        "kind": "dense",
        "n": n,
        "ms": 1e3 * elapsed / steps,
        "steps": steps,
        "max_abs_diff": err,
        "peak_mb": peak_rss_mb(),
    }


def worker_run(
    n: int,
    algorithm: str,
    duration: float,
    backend: str | None,
    safety: str = "on",
    integrator: str = "implicit-damping",
) -> dict:
    from flocking.engine.simulation import SimConfig, simulate

    state, world = make_world(n, "obstacles")
    law = make_law(algorithm, backend)
    extra = {"safety": safety, "integrator": integrator}
    cfg = SimConfig(dt=0.01, duration=0.05, record_every=25, stop_when_settled=True, **extra)
    simulate(law, state, world, cfg)  # warm-up
    cfg = SimConfig(dt=0.01, duration=duration, record_every=25, stop_when_settled=True, **extra)
    t0 = time.perf_counter()
    traj = simulate(law, state, world, cfg)
    elapsed = time.perf_counter() - t0
    n_steps = int(round(traj.t[-1] / 0.01))
    return {
        "kind": "run",
        "n": n,
        "algorithm": algorithm,
        "seconds": elapsed,
        "steps": n_steps,
        "ms": 1e3 * elapsed / max(n_steps, 1),
        "frames": traj.n_frames,
        "peak_mb": peak_rss_mb(),
    }


LOOP = ["on", "implicit-damping"]  # safety, integrator: set by main from the options


def spawn(args: list[str]) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", *args, *LOOP]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        raise SystemExit(f"worker failed: {' '.join(args)}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --- the report ----------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)), help="comma-separated n")
    ap.add_argument("--steps", type=int, default=None, help="steps timed per size (default: auto)")
    ap.add_argument("--backend", default=None, help="auto, numpy or numba (FLOCKING_BACKEND)")
    ap.add_argument("--worlds", default="free,obstacles")
    ap.add_argument("--no-dense", action="store_true", help="skip the dense reference")
    ap.add_argument("--no-runs", action="store_true", help="skip the whole-run timings")
    ap.add_argument("--run-duration", type=float, default=20.0, help="[s] simulated per run")
    ap.add_argument("--safety", default="on", choices=("on", "off"), help="the safety layer")
    ap.add_argument(
        "--integrator", default="implicit-damping", choices=("explicit", "implicit-damping")
    )
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        kind, *rest = a.worker
        loop = rest[-2:]
        rest = rest[:-2]
        be = None if rest[-1] == "-" else rest[-1]
        if kind == "step":
            res = worker_step(int(rest[0]), rest[1], rest[2], int(rest[3]), be, *loop)
        elif kind == "dense":
            res = worker_dense(int(rest[0]), int(rest[1]))
        else:
            res = worker_run(int(rest[0]), rest[1], float(rest[2]), be, *loop)
        print(json.dumps(res))
        return 0

    from flocking.core.compiled import numba_available, resolve_backend

    LOOP[:] = [a.safety, a.integrator]
    sizes = [int(s.replace("_", "")) for s in a.sizes.split(",") if s]
    worlds = [w for w in a.worlds.split(",") if w]
    be = a.backend or "-"
    today = dt.date.today().isoformat()
    numba_v = "absent"
    if numba_available():
        import numba

        numba_v = numba.__version__
    import scipy

    print(f"## Step benchmark, {today}\n")
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"numba {numba_v}; backend {resolve_backend(a.backend)}; safety {a.safety}, integrator "
        f"{a.integrator}; dt = 0.01 s, grid spacing 7 m, "
        "Verlet skin 1 m. Times are means over the steps shown, rebuilds of the lists included; "
        "memory is the peak RSS of the process (one per row).\n"
    )
    rows = []
    dense = {}
    for n in sizes:
        steps = a.steps or default_steps(n)
        for w in worlds:
            for alg in ("olfati-saber", "fmoa"):
                r = spawn(["step", str(n), alg, w, str(steps), be])
                rows.append(r)
                print(f"  ... n={n} {w} {alg}: {r['ms']:.4g} ms/step", file=sys.stderr)
        if not a.no_dense and n <= DENSE_MAX:
            dense[n] = spawn(["dense", str(n), str({100: 300, 1_000: 10}.get(n, 1)), "-"])
    print("| n | world | law | ms / step | us / agent / step | steps (rebuilds) "
          "| near obstacle | peak MB | dense ms / step | dense / fast |")  # fmt: skip
    print("|---:|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        dense_row = r["algorithm"] == "olfati-saber" and r["world"] == "obstacles"
        d = dense.get(r["n"]) if dense_row else None
        d_ms = f"{d['ms']:.4g}" if d else ""
        ratio = f"{d['ms'] / r['ms']:.0f}x" if d else ""
        print(
            f"| {r['n']:,} | {r['world']} | {r['algorithm']} | {r['ms']:.4g} "
            f"| {1e3 * r['ms'] / r['n']:.3g} | {r['steps']} ({r['rebuilds']}) "
            f"| {100 * r['near_obstacle']:.0f}% | {r['peak_mb']:.0f} | {d_ms} | {ratio} |"
        )
    if dense:
        worst = max(d["max_abs_diff"] for d in dense.values())
        print(f"\nDense reference vs fast accelerations: max |difference| = {worst:.2e} m/s^2.")

    if not a.no_runs:
        print(f"\nWhole runs (`simulate`, obstacles world, {a.run_duration:g} s simulated, "
              "record_every 25, settled check on):\n")  # fmt: skip
        print("| n | law | steps | frames | wall s | ms / step | peak MB |")
        print("|---:|---|---:|---:|---:|---:|---:|")
        for n in (100, 1_000):
            for alg in ("olfati-saber", "fmoa"):
                r = spawn(["run", str(n), alg, str(a.run_duration), be])
                print(
                    f"| {n:,} | {alg} | {r['steps']} | {r['frames']} | {r['seconds']:.2f} "
                    f"| {r['ms']:.3g} | {r['peak_mb']:.0f} |"
                )

    print("\nTargets:")
    by = {(r["n"], r["world"], r["algorithm"]): r for r in rows}
    for n, limit in TARGETS_MS.items():
        got = [r for r in rows if r["n"] == n]
        if got:
            worst = max(got, key=lambda r: r["ms"])
            ok = worst["ms"] <= limit
            print(
                f"- n = {n:,}: at most {limit:g} ms/step: worst {worst['ms']:.4g} ms "
                f"({worst['algorithm']}, {worst['world']}): {'met' if ok else 'NOT met'}"
            )
    big = [r for r in rows if r["n"] == 1_000_000]
    if big:
        mem = max(r["peak_mb"] for r in big)
        print(f"- n = 1,000,000 in at most 4 GB: peak {mem:.0f} MB: "
              f"{'met' if mem <= MEMORY_TARGET_MB else 'NOT met'}")  # fmt: skip
    for w in worlds:
        for alg in ("olfati-saber", "fmoa"):
            lo, hi = by.get((1_000, w, alg)), by.get((1_000_000, w, alg))
            if lo and hi:
                ratio = (hi["ms"] / hi["n"]) / (lo["ms"] / lo["n"])
                print(
                    f"- cost per agent, n = 1e6 vs 1e3 ({alg}, {w}): {ratio:.2f}x: "
                    f"{'met' if ratio <= 2.0 else 'NOT met'} (within 2x)"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
