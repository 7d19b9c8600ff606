"""Benchmark of the one-camera sphere detector (issue 19) against the renderer's ground truth.

Seeded scenes: the paper room (10 x 8 x 3 m) and 1-3 textured spheres of radius 0.3-0.8 m. One
sphere lies ahead on the path (``head-on``: through its centre; ``lateral``: offset on a
collision course, |offset| < R; ``near-miss``: the path passes with 0.3 m to spare), the
others off the path; ``none``: no sphere. Speeds 0.5, 1, 2 m/s. The camera flies on an Iris
of :mod:`flocking.quad` tracking the straight path (attitude and velocity from the quadrotor
simulator, true position), from a run-up until the path reaches the sphere or the far wall.

Metrics (the issue's): warning time (true time to contact at the first confirmed detection of
the sphere on the path, collision-course runs at 1 m/s), detection rate after confirmation
(frames with >= 30 sphere pixels and true time to contact <= the warning level 1.5 s), false
alarms (confirmed tracks matching no sphere, per 100 frame pairs), time-to-contact error
(relative, 0.5-2 s at 160 x 120, 0.5-3 s at 320 x 240 and larger, the issue's ranges), sphere
estimate error within 2 m of surface range, processing time per frame (detector + tracker, CPU
time of one thread, OpenCV on one thread).

The detector and tracker are driven by the closed loop's own call,
:func:`flocking.perception.tracker.detect_and_track` (the tracker told whether the detector
measured in the frame), so the benchmark measures what the loop flies.

Run: ``.venv/bin/python benchmarks/bench_perception.py [--runs N] [--size 160x120]``; writes
docs/results/perception.md (160 x 120) or docs/results/perception-W.md (other sizes, e.g.
perception-320.md), with the command, date and commit, and prints it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from provenance import commit as _commit

KINDS = ("head-on", "lateral", "near-miss", "none")
SPEEDS = (0.5, 1.0, 2.0)
WARNING = 1.5  # [s] the warning level
MATCH = 0.6  # [m] a track matches a sphere when its centre is within max(MATCH, R)
TTC_MIN = 0.5  # [s] the time-to-contact error is judged from this time to contact ...


def ttc_max(size: tuple[int, int]) -> float:
    """... up to this one [s]: the issue's 3 s at 320 x 240 (and larger), 2 s at 160 x 120."""
    return 3.0 if size[0] >= 320 and size[1] >= 240 else 2.0


def make_scene(rng: np.random.Generator, kind: str):
    """Start, heading (unit, horizontal), spheres [(c, R)], index of the one on the path."""
    start = np.array([1.2, rng.uniform(2.5, 5.5), rng.uniform(1.4, 2.0)])
    yaw = rng.uniform(-0.15, 0.15)
    head = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    side = np.array([-head[1], head[0], 0.0])
    spheres = []
    main = None
    if kind != "none":
        r = rng.uniform(0.3, 0.8)
        ahead = rng.uniform(4.5, 6.0)
        if kind == "head-on":
            off = 0.0
        elif kind == "lateral":
            off = rng.choice([-1, 1]) * rng.uniform(0.2, 0.7) * r
        else:
            off = rng.choice([-1, 1]) * (r + 0.3)
        c = start + ahead * head + off * side
        c[2] = np.clip(c[2] + rng.uniform(-0.1, 0.1), r + 0.05, 3.0 - r - 0.05)
        spheres.append((c, r))
        main = 0
    for _ in range(int(rng.integers(0, 3)) if kind != "none" else 0):
        r = rng.uniform(0.3, 0.8)
        c = (
            start
            + rng.uniform(3.0, 7.0) * head
            + rng.choice([-1, 1]) * rng.uniform(1.6, 2.5) * side
        )
        c[1] = np.clip(c[1], r + 0.1, 8.0 - r - 0.1)
        c[2] = rng.uniform(r + 0.05, 3.0 - r - 0.05)
        spheres.append((c, r))
    return start, head, spheres, main


def path_ttc(p, v, c, r) -> float:
    """Time until the straight path p + v t meets the sphere (inf when it misses)."""
    d = p - c
    a = v @ v
    b = 2 * (d @ v)
    cc = d @ d - r * r
    disc = b * b - 4 * a * cc
    if disc < 0 or a == 0:
        return math.inf
    t = (-b - math.sqrt(disc)) / (2 * a)
    return t if t >= 0 else math.inf


def run_one(seed: int, kind: str, speed: float, size: tuple[int, int]) -> dict:
    import cv2

    from flocking.perception import CameraSpec, Renderer, Scene
    from flocking.perception.detector import SphereDetector
    from flocking.perception.tracker import SphereTracker, detect_and_track
    from flocking.quad.fleet import QuadFleet
    from flocking.quad.params import IRIS
    from flocking.quad.setpoint import Setpoint

    cv2.setNumThreads(1)  # processing is measured on one core, as CPU time of this thread
    rng = np.random.default_rng(seed)
    start, head, spheres, main = make_scene(rng, kind)
    spec = CameraSpec(width=size[0], height=size[1])
    scene = Scene.room(spheres=[(tuple(c), r) for c, r in spheres])
    ren = Renderer(spec, scene)
    det = SphereDetector(spec, scene)
    trk = SphereTracker(spec)
    fleet = QuadFleet(IRIS)
    yaw = math.atan2(head[1], head[0])
    runup = 1.0  # [s] accelerate on the path before the camera starts
    state = fleet.hover((start - head * speed * runup)[None, :], yaw)
    fps = spec.fps
    vel = head * speed
    out = {"kind": kind, "speed": speed, "frames": 0, "false": 0, "warn": None, "in_view": 0,
           "detected": 0, "ttc_err": [], "c_err": [], "r_err": [], "ms": []}  # fmt: skip
    false_ids: set[int] = set()
    confirmed_main = False
    t_start = runup
    t_end = t_start + 9.0 / speed
    k = 0
    while True:
        t = k / fps
        sp = Setpoint(position=(start + vel * (t - t_start))[None, :], velocity=vel[None, :],
                      yaw=np.array([yaw]))  # fmt: skip
        state = fleet.advance(state, sp, 1.0 / fps) if k else state
        k += 1
        if t < t_start:
            continue
        p, v, att = state.q[0], state.p[0], state.att[0]
        if t > t_end or not (0.3 < p[0] < 9.7):
            break
        ttc_main = path_ttc(p, v, *spheres[main]) if main is not None else math.inf
        surf = min((np.linalg.norm(p - c) - r for c, r in spheres), default=math.inf)
        if surf < 0.3:
            break
        frame = ren.render(t, p, att, rng)
        t0 = time.thread_time()
        # the closed loop's own call (perception.fleet, gcs.video_link): the tracker is told
        # whether the detector measured, so a frame without parallax is no miss
        ests, conf = detect_and_track(det, trk, t, frame.image, p, att, v)
        out["ms"].append(1e3 * (time.thread_time() - t0))
        out["frames"] += 1
        match = {}
        for tr in conf:
            errs = [np.linalg.norm(tr.center - c) for c, _ in spheres]
            j = int(np.argmin(errs)) if errs else -1
            if j >= 0 and errs[j] <= max(MATCH, spheres[j][1]):
                match.setdefault(j, tr)
            elif tr.ident not in false_ids:
                false_ids.add(tr.ident)
                out["false"] += 1
        if main is None:
            continue
        c, r = spheres[main]
        pix = int(np.count_nonzero(frame.ids == scene.sphere_id(main)))
        if main in match and not confirmed_main:
            confirmed_main = True
            out["warn"] = ttc_main
        if confirmed_main and pix >= 30 and ttc_main <= WARNING:
            out["in_view"] += 1
            out["detected"] += int(main in match)
        # per-frame estimates of the path's sphere (the nearest estimate to it)
        if ests:
            e = min(ests, key=lambda e: np.linalg.norm(e.center - c))
            if np.linalg.norm(e.center - c) <= max(MATCH, r):
                los = (np.linalg.norm(c - p) - r) / max(v @ (c - p) / np.linalg.norm(c - p), 1e-9)
                if TTC_MIN <= los <= ttc_max(size):
                    out["ttc_err"].append(abs(e.ttc - los) / los)
        if main in match and np.linalg.norm(c - p) - r <= 2.0:
            tr = match[main]
            out["c_err"].append(float(np.linalg.norm(tr.center - c)))
            out["r_err"].append(abs(tr.radius - r))
    out["collision"] = kind in ("head-on", "lateral")
    return out


def _pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def table(results: list[dict], size) -> str:
    coll1 = [r for r in results if r["collision"] and r["speed"] == 1.0]
    warns = [r["warn"] if r["warn"] is not None else 0.0 for r in coll1]
    ok = sum(w >= WARNING for w in warns)
    in_view = sum(r["in_view"] for r in results)
    det = sum(r["detected"] for r in results)
    none = [r for r in results if r["kind"] == "none"]
    withobs = [r for r in results if r["kind"] != "none"]

    def fa(rs):
        fr = sum(r["frames"] for r in rs)
        return 100.0 * sum(r["false"] for r in rs) / fr if fr else float("nan")

    ttc = np.concatenate([r["ttc_err"] for r in results]) if results else np.array([])
    ce = np.concatenate([r["c_err"] for r in results])
    re_ = np.concatenate([r["r_err"] for r in results])
    ms = np.concatenate([r["ms"] for r in results])
    rows = [
        ("warning time >= 1.5 s (collision course, 1 m/s)", f"{ok} / {len(coll1)} runs "
         f"(median {_pct(warns, 50):.2f} s, min {min(warns, default=float('nan')):.2f} s)",
         ">= 95% of runs"),
        ("detection rate after confirmation", f"{det / in_view:.3f} ({det} / {in_view} frames)"
         if in_view else "n/a", ">= 0.9"),
        ("false alarms per 100 frame pairs, no obstacle", f"{fa(none):.2f}", "<= 1"),
        ("false alarms per 100 frame pairs, with obstacles", f"{fa(withobs):.2f}", "<= 5"),
        (f"TTC error (relative), TTC {TTC_MIN:g}-{ttc_max(size):g} s",
         f"median {_pct(ttc, 50):.3f}, p90 {_pct(ttc, 90):.3f} ({len(ttc)} frames)",
         "median <= 0.10, p90 <= 0.25"),
        ("centre error within 2 m of surface range", f"median {_pct(ce, 50):.3f} m, p90 "
         f"{_pct(ce, 90):.3f} m ({len(ce)} frames)", "median <= 0.15, p90 <= 0.30 m"),
        ("radius error within 2 m of surface range", f"median {_pct(re_, 50):.3f} m",
         "median <= 0.05 m"),
        ("processing per frame (detector + tracker, CPU time, one core)",
         f"median {_pct(ms, 50):.1f} ms, p95 "
         f"{_pct(ms, 95):.1f} ms", "<= 33 ms"),
    ]  # fmt: skip
    counts = ", ".join(f"{k}: {sum(r['kind'] == k for r in results)}" for k in KINDS)
    lines = [f"Camera {size[0]} x {size[1]}, {len(results)} runs ({counts}), "
             f"speeds {', '.join(map(str, SPEEDS))} m/s.", "",
             "| metric | measured | issue's target |", "|---|---|---|"]  # fmt: skip
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs per kind and speed")
    parser.add_argument("--size", default="160x120", help="camera WxH (default 160x120)")
    parser.add_argument("--out", default=None, help="the page (default docs/results/"
                        "perception.md at 160x120, perception-W.md at other sizes)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=1, help="runs in parallel processes")
    args = parser.parse_args()
    try:
        size = tuple(int(x) for x in args.size.split("x"))
    except ValueError:
        size = ()
    if len(size) != 2 or min(size) <= 0:
        parser.error(f"--size: must be WxH with W, H > 0, got {args.size!r}")
    if args.out is None:
        tail = "" if size == (160, 120) else f"-{size[0]}"
        args.out = f"docs/results/perception{tail}.md"
    commit = _commit()  # read before the runs: the code measured is the code at this commit
    jobs = [(kind, speed) for kind in KINDS for speed in SPEEDS for _ in range(args.runs)]
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_one, range(len(jobs)), *zip(*jobs, strict=True),
                                [size] * len(jobs)))  # fmt: skip
    cmd = "python " + " ".join(["benchmarks/bench_perception.py", *sys.argv[1:]])
    text = "\n".join([
        "# One-camera sphere detector: measured against the renderer's ground truth", "",
        f"Command: `{cmd}`  ", f"Date: {dt.date.today().isoformat()}, commit {commit}", "",
        table(results, size), "",
    ])  # fmt: skip
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
