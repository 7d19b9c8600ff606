"""Global guidance (issue 24) measured: trap layouts settled, open layouts' path ratio, planning
time, and the planning time of a 10,000-agent flock in a 2 km x 2 km field.

    python benchmarks/guidance.py --seeds 10 --workers 2 --out docs/results/guidance.md
    python benchmarks/guidance.py --only planning --out docs/results/guidance-planning.md

Every run is a built-in scenario of :data:`flocking.experiments.suite.TRAPS` (traps) or of the
suite (open layouts), once with ``guidance.global = "off"`` and once with the mode given, on the
same seeds. The page records the command, the date, the commit and the machine's load average
(the machine may be shared: wall times are upper bounds then).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

OPEN = ("paper", "head-on", "behind", "staggered", "door", "corridor", "sparse-field", "squeeze")


def one_run(job: tuple[str, str, int, str]) -> dict:
    """Run ``(scenario, law, seed, mode)``; its metrics and the run's wall time."""
    from flocking.runs.runner import run_scenario
    from flocking.scenarios import load_scenario

    name, law, seed, mode = job
    over = [f'guidance.global="{mode}"'] if mode != "off" else []
    scen = load_scenario(name, overrides=over, algorithm=law, seed=seed)
    t0 = time.perf_counter()
    m = dict(run_scenario(scen, source=name).metrics)
    m["wall_s"] = time.perf_counter() - t0
    m["mode"] = mode
    return m


def planning_10k(resolution: float) -> dict:
    """Plan (grid, grown obstacles, graph, search, path) for 10,000 agents in a 2 km field."""
    from flocking.model.world import SwarmState
    from flocking.navigation.wiring import guide_for
    from flocking.scenarios import build_world, scenario_from_dict

    rng = np.random.default_rng(0)
    spheres = [
        {"center": [float(x), float(y)], "radius": float(r)}
        for x, y, r in zip(
            rng.uniform(400, 1600, 150),
            rng.uniform(0, 2000, 150),
            rng.uniform(5, 25, 150),
            strict=True,
        )
    ]
    raw = {
        "name": "field-2km",
        "agents": {"count": 10000, "region": [[0.0, 0.0], [300.0, 2000.0]]},
        "obstacles": {"spheres": spheres},
        "target": {"position": [1990.0, 1000.0]},
        "guidance": {"global": "per-agent", "resolution": resolution, "margin": 0.0},
    }
    scen = scenario_from_dict(raw, "field-2km")
    world = build_world(scen)
    q = np.column_stack([rng.uniform(0, 300, 10000), rng.uniform(0, 2000, 10000)])
    state = SwarmState(0.0, q, np.zeros_like(q))
    t0, c0 = time.perf_counter(), time.process_time()
    guide = guide_for(scen, world, state)
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    t1 = time.perf_counter()
    guide.steer(state)
    steer = time.perf_counter() - t1
    g = guide.planner.grid
    return {"resolution": resolution, "cells": g.size, "shape": g.shape, "plan_s": total,
            "plan_cpu_s": cpu, "steer_s": steer}  # fmt: skip


def header(args: argparse.Namespace) -> list[str]:
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    load = os.getloadavg()
    return [
        "<!-- written by benchmarks/guidance.py; do not edit by hand -->",
        "",
        f"Command: `python benchmarks/guidance.py {' '.join(sys.argv[1:])}`",
        f"Date: {dt.datetime.now().isoformat(timespec='seconds')}; commit {commit}; "
        f"{os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        "(1 / 5 / 15 min) at the end.",
        "",
    ]


def trap_table(rows: list[dict]) -> list[str]:
    out = [
        "| scenario | law | guidance | settled | collision steps | agent-steps inside | "
        "planning [s] (mean) | planning / wall | re-plans |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    keys = sorted({(r["scenario"], r["algorithm"], r["mode"]) for r in rows})
    for s, law, mode in keys:
        g = [r for r in rows if (r["scenario"], r["algorithm"], r["mode"]) == (s, law, mode)]
        plan = [r.get("planning_s", 0.0) for r in g]
        frac = max(r.get("planning_s", 0.0) / r["wall_s"] for r in g)
        out.append(
            f"| {s} | {law} | {mode} | {sum(bool(r['settled']) for r in g)}/{len(g)} | "
            f"{sum(int(r['collision_steps']) for r in g)} | "
            f"{sum(int(r['agent_steps_inside']) for r in g)} | "
            f"{np.mean(plan):.3f} | {100 * frac:.2f} % (max) | "
            f"{sum(int(r.get('replans', 0)) for r in g)} |"
        )
    return out


def ratio_interval(ratios: list[float]) -> str:
    """The 95% t-interval of the paired ratios' geometric mean (on their logs), or "—" with
    fewer than two pairs."""
    if len(ratios) < 2:
        return "—"
    from scipy import stats

    logs = np.log(ratios)
    half = stats.t.ppf(0.975, len(logs) - 1) * logs.std(ddof=1) / np.sqrt(len(logs))
    return f"{np.exp(logs.mean() - half):.3f}-{np.exp(logs.mean() + half):.3f}"


def ratio_table(rows: list[dict], mode: str) -> list[str]:
    out = [
        "| scenario | law | success off | success on | paired path ratio on/off (mean, "
        "settled pairs) | 95% CI (t on log ratios) | pairs |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for s, law in sorted({(r["scenario"], r["algorithm"]) for r in rows}):
        by = {
            (r["seed"], r["mode"]): r for r in rows if (r["scenario"], r["algorithm"]) == (s, law)
        }
        seeds = sorted({k[0] for k in by})
        ok = {
            m: sum(bool(by[(k, m)]["settled"]) for k in seeds if (k, m) in by)
            for m in ("off", mode)
        }
        # pairs where both runs settled (the flocking path length is NaN otherwise)
        ratios = [
            by[(k, mode)]["flocking_path_length"] / by[(k, "off")]["flocking_path_length"]
            for k in seeds
            if (k, "off") in by and (k, mode) in by
            and by[(k, "off")]["settled"] and by[(k, mode)]["settled"]
            and by[(k, "off")]["flocking_path_length"] > 0
        ]  # fmt: skip
        mean = f"{np.mean(ratios):.3f}" if ratios else "—"
        out.append(
            f"| {s} | {law} | {ok['off']}/{len(seeds)} | {ok[mode]}/{len(seeds)} | {mean} | "
            f"{ratio_interval(ratios)} | {len(ratios)} |"
        )
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--laws", default="fmoa,olfati-saber")
    ap.add_argument("--mode", default="per-agent", choices=["carrot", "per-agent"])
    ap.add_argument("--traps", default=None, help="comma list (default: the TRAPS suite)")
    ap.add_argument("--open", default=",".join(OPEN), help="comma list of open layouts, or ''")
    ap.add_argument("--only", choices=["all", "traps", "open", "planning"], default="all")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--no-off", action="store_true", help="trap layouts: only the guided runs (no baseline)"
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    from flocking.experiments.suite import TRAPS

    traps = TRAPS if args.traps is None else tuple(filter(None, args.traps.split(",")))
    opens = tuple(filter(None, args.open.split(",")))
    laws = args.laws.split(",")
    lines: list[str] = ["# Global guidance (issue 24)", ""]
    body: list[str] = []
    if args.only in ("all", "planning"):
        body += ["## Planning a 10,000-agent flock in a 2 km x 2 km field", "",
                 "150 random circles; grid, grown obstacles, graph, one search and the path, then "
                 "one steer of all 10,000 agents.", "",
                 "Wall time, and the CPU time of this process (on a shared machine the wall "
                 "time is mostly waiting for a core).", "",
                 "| resolution [m] | cells | plan, wall [s] | plan, CPU [s] | one steer [s] |",
                 "| ---: | ---: | ---: | ---: | ---: |"]  # fmt: skip
        for res in (2.0, 4.0):
            p = planning_10k(res)
            body.append(
                f"| {res:g} | {p['cells']} | {p['plan_s']:.2f} | {p['plan_cpu_s']:.2f} | "
                f"{p['steer_s']:.4f} |"
            )
        body.append("")
    jobs = []
    if args.only in ("all", "traps"):
        modes = (args.mode,) if args.no_off else ("off", args.mode)
        jobs += [(s, law, k, m) for s in traps for law in laws for k in range(args.seeds)
                 for m in modes]  # fmt: skip
    if args.only in ("all", "open"):
        jobs += [(s, law, k, m) for s in opens for law in laws for k in range(args.seeds)
                 for m in ("off", args.mode)]  # fmt: skip
    rows: list[dict] = []
    write_page(args, lines, body, rows, traps, opens, len(jobs))
    if jobs:
        with ProcessPoolExecutor(args.workers) as pool:
            for r in pool.map(one_run, jobs, chunksize=1):
                rows.append(r)
                print(json.dumps({k: r[k] for k in ("scenario", "algorithm", "seed", "mode",
                                                    "settled", "wall_s")}), flush=True)  # fmt: skip
                write_page(args, lines, body, rows, traps, opens, len(jobs))
    print(f"wrote {args.out}")
    return 0


def write_page(args, lines, body, rows, traps, opens, n_jobs) -> None:
    """The page with the runs done so far (rewritten after each: an interrupted measurement
    keeps what it measured, and says how much)."""
    body = list(body)
    if len(rows) < n_jobs:
        body += [f"**Partial: {len(rows)} of {n_jobs} runs done** (each row counts the "
                 "seeds it has).", ""]  # fmt: skip
    trap_rows = [r for r in rows if r["scenario"] in traps]
    open_rows = [r for r in rows if r["scenario"] in opens]
    if trap_rows:
        body += [f"## Trap layouts, {args.seeds} seeds", ""] + trap_table(trap_rows) + [""]
    if open_rows:
        body += [f"## Open layouts, {args.seeds} seeds: {args.mode} against off", ""]
        body += ratio_table(open_rows, args.mode) + [""]
        body += trap_table(open_rows) + [""]
    Path(args.out).write_text("\n".join(lines + header(args) + body) + "\n")


if __name__ == "__main__":
    sys.exit(main())
