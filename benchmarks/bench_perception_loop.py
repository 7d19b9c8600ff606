"""Closed loop of issue 19: `formation-camera` flown with the spheres known, seen by the cameras,
and seen through 100 ms of added video delay, seed by seed.

Judged on the true spheres: the least body clearance of any vehicle to any true sphere (below
zero: a vehicle's body was inside one), and the total path against the same seed with the
spheres known (the issue's bound: at most 1.2 x). The perception figures are those of
``metrics.json`` (:mod:`flocking.perception.loop_metrics`).

Run: ``.venv/bin/python benchmarks/bench_perception_loop.py [--seeds 10] [--workers 2]``;
writes docs/results/perception-loop.md (command, date, commit) and prints it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from provenance import commit as _commit

CASES = {
    "known": ["perception.camera=off"],
    "camera": ["perception.camera=on", "perception.delay=0"],
    "camera+100ms": ["perception.camera=on", "perception.delay=0.1"],
}
BOUND = 1.2


def fly(job: tuple[str, int, list[str]]) -> dict:
    """One run: its case, seed and figures."""
    import cv2

    from flocking.formation.builtin_scenarios import load_formation
    from flocking.formation.run import run_formation

    cv2.setNumThreads(1)  # one core per run
    case, seed, extra = job
    t0 = time.process_time()
    r = run_formation(load_formation("formation-camera", CASES[case] + extra, seed))
    m = r.metrics
    return {
        "case": case,
        "seed": seed,
        "min_clearance": m["min_clearance"],
        "inside_steps": m["inside_steps"],
        "collision_steps": m["collision_steps"],
        "path": m["path_length_total"],
        "room_clearance": m.get("room_min_clearance"),
        "rms_final": m["formation_rms_final"],
        "detected": m.get("perception_spheres_detected"),
        "false_per_100": m.get("perception_false_alarms_per_100_frames"),
        "false_tracks_per_100": m.get("perception_false_alarm_tracks_per_100_frames"),
        "warn_min": m.get("perception_warning_time_min"),
        "warn_range_min": m.get("perception_warning_range_min"),
        "cpu": time.process_time() - t0,
    }


def _f(x, fmt=".2f") -> str:
    return "n/a" if x is None else format(x, fmt)


def table(rows: list[dict], seeds: list[int]) -> str:
    by = {(r["case"], r["seed"]): r for r in rows}
    lines = [
        "| seed | case | least body clearance [m] | inside steps | path [m] | path / known "
        "| final RMS [m] | spheres detected | false obstacles / 100 frames | false track-frames "
        "/ 100 frames | least warning [s] (range [m]) | least room clearance [m] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for case in CASES:
        ratios, clears, inside, rooms = [], [], 0, []
        for s in seeds:
            r = by.get((case, s))
            if r is None:
                continue
            known = by.get(("known", s))
            ratio = r["path"] / known["path"] if known else None
            if ratio is not None:
                ratios.append(ratio)
            clears.append(r["min_clearance"])
            if r.get("room_clearance") is not None:
                rooms.append(r["room_clearance"])
            inside += r["inside_steps"] > 0
            lines.append(
                f"| {s} | {case} | {_f(r['min_clearance'], '.3f')} | {r['inside_steps']} | "
                f"{r['path']:.2f} | {_f(ratio, '.3f')} | {_f(r['rms_final'], '.3f')} | "
                f"{_f(r['detected'], 'd')} | {_f(r.get('false_tracks_per_100'))} | "
                f"{_f(r['false_per_100'])} | {_f(r['warn_min'])} ({_f(r['warn_range_min'])}) | "
                f"{_f(r.get('room_clearance'), '.3f')} |"
            )
        summary[case] = (len(clears), inside, min(clears, default=None),
                         max(ratios, default=None), min(rooms, default=None))  # fmt: skip
    head = [
        "| case | runs | runs with a body inside a true sphere | least body clearance [m] "
        f"| largest path / known (bound {BOUND}) | least body clearance to the room's floor "
        "and ceiling [m] |",
        "|---|---|---|---|---|---|",
    ]
    for case, (n, inside, clear, ratio, room) in summary.items():
        head.append(f"| {case} | {n} | {inside} | {_f(clear, '.3f')} | {_f(ratio, '.3f')} | "
                    f"{_f(room, '.3f')} |")  # fmt: skip
    return "\n".join(head + ["", "Per seed:", ""] + lines)


def main() -> None:
    """Fly the cases, write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], help="extra scenario overrides")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" /
                                         "results" / "perception-loop.md"))  # fmt: skip
    args = ap.parse_args()
    seeds = list(range(args.seeds))
    jobs = [(case, s, args.set) for s in seeds for case in CASES]
    commit = _commit()
    rows: list[dict] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(fly, jobs):
            rows.append(row)
            # the table so far, rewritten after every run (a long benchmark leaves a partial one)
            write(args.out, rows, seeds, commit, len(jobs))
    print(Path(args.out).read_text())


def write(out: str, rows: list[dict], seeds: list[int], commit: str, total: int) -> None:
    """Write the page for the runs done so far."""
    cpu = np.array([r["cpu"] for r in rows if r["case"] != "known"])
    cmd = " ".join(["python", "benchmarks/bench_perception_loop.py", *sys.argv[1:]])
    done = "" if len(rows) == total else f"**Partial: {len(rows)} of {total} runs done.**"
    text = "\n".join([
        "# Closed loop with one camera per vehicle: `formation-camera`",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {dt.date.today().isoformat()}, commit {commit}",
        "",
        done,
        "",
        "Six Iris, two spheres of radius 0.6 m on the paths of four of them, 1 m/s; the "
        "guidance avoids only the spheres the cameras confirm (known: the same seed with the "
        "spheres given to the guidance). Clearances are of the vehicle's body (radius "
        "0.384 m) to the true spheres' surfaces. False obstacles: confirmed tracks that "
        "matched no true sphere (within max(0.6 m, R)), per 100 frames processed (all "
        "vehicles), the issue's count (at most 5 in scenes with obstacles); false "
        "track-frames: the same tracks counted once per frame they stayed confirmed. Room "
        "clearance: the bodies' least clearance to the room's floor and 3 m ceiling "
        "(`room_min_clearance`; negative: a body crossed one; n/a: the scenario has no room).",
        "",
        table(rows, seeds),
        "",
        f"CPU per camera run: median {np.median(cpu):.0f} s (six cameras at 30 fps, "
        f"detector and renderer, one core)." if len(cpu) else "",
        "",
    ])  # fmt: skip
    Path(out).write_text(text)


if __name__ == "__main__":
    main()
