"""Issue 19 through the station: `formation-camera` flown by `flocking.gcs.station.fly_mission`
with six simulated vehicles (`flocking sitl`'s SimFleet, the quadrotor cascade), each with a
camera whose frames go over its own video link; the station detects the spheres and the
guidance avoids only what it saw. Each seed is flown twice: with the cameras, and with the
spheres known (``perception.camera = "off"``), from the same starts (the scenario's seeded
start positions, on the ground).

Judged on the true spheres: the least body clearance of any vehicle to any true sphere
(below zero: a body inside one), the total path against the known-spheres flight of the same
seed (the issue's bound: 1.2), and the video byte rate each vehicle's link carried (measured
at the station over the mission), against the documented rate.

Everything in one process on a lockstep clock (mission time does not depend on the load).

Run: ``PYTHONPATH=src python benchmarks/bench_station_camera.py [--seeds 3]``; writes
docs/results/station-camera.md (command, date, commit) and prints it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import socket
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

from flocking.base.clock import LockstepClock  # noqa: E402
from flocking.formation.builtin_scenarios import load_formation  # noqa: E402
from flocking.formation.run import start_positions  # noqa: E402
from flocking.gcs.mission_file import mission_from_dict  # noqa: E402
from flocking.gcs.station import fly_mission  # noqa: E402
from flocking.mavlink.video import byte_rate  # noqa: E402
from flocking.perception.scene import Scene  # noqa: E402
from flocking.scenarios.toml_io import read_toml  # noqa: E402
from flocking.sitl.sim_vehicle import SimFleet  # noqa: E402
from flocking.sitl.video import SimVideo  # noqa: E402
from provenance import commit as _commit

N = 6
SCALE = 5.0
BOUND = 1.2
ORIGIN = [47.3977, 8.5456, 488.0]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mission(seed: int, camera: bool, ports, vports, delay: float = 0.0):
    ref = resources.files("flocking.formation") / "builtin" / "formation-camera.toml"
    with resources.as_file(ref) as path:
        raw = read_toml(Path(path))
    raw["seed"] = seed
    raw["perception"] = {**raw.get("perception", {}), "camera": "on" if camera else "off",
                         "delay": delay}  # fmt: skip
    raw["vehicle"] = [
        {"sysid": i + 1, "url": f"udpin:127.0.0.1:{p}", "video": f"127.0.0.1:{v}"}
        for i, (p, v) in enumerate(zip(ports, vports, strict=True))
    ]
    raw["station"] = {
        "time_scale": SCALE, "setpoint_hz": 10.0, "telemetry_hz": 10.0, "link_rate": 1e6,
        "takeoff_altitude": 2.0, "hold": 2.0, "status_every": 0.0, "discover_timeout": 20.0,
        "set_params": {"FS_GCS_ENABLE": 5}, "origin": ORIGIN,
    }  # fmt: skip
    return mission_from_dict(raw, f"formation-camera seed {seed} via the station")


def fly(seed: int, camera: bool, delay: float = 0.0) -> dict:
    """One station flight; its figures."""
    scenario = load_formation("formation-camera", seed=seed)
    starts = start_positions(scenario, np.random.default_rng(seed))
    starts[:, 2] = 0.0  # on the ground: the station takes them off
    ports = [free_port() for _ in range(N)]
    vports = [free_port() for _ in range(N)]
    m = mission(seed, camera, ports, vports, delay if camera else 0.0)
    clock = LockstepClock(time_scale=SCALE)
    cam = None
    if camera:
        pt = m.scenario.perception
        scene = Scene.room(spheres=[(tuple(c), r) for c, r in m.scenario.spheres])
        cam = SimVideo(pt.spec, scene, [("127.0.0.1", v) for v in vports],
                       list(range(1, N + 1)), np.random.default_rng([seed, 19]))  # fmt: skip
    t0 = time.perf_counter()
    with clock.participant("benchmark"), tempfile.TemporaryDirectory() as tmp:
        fleet = SimFleet([f"udpout:127.0.0.1:{p}" for p in ports], count=N, positions=starts,
                         clock=clock, video=cam).start()  # fmt: skip
        try:
            run = fly_mission(m, Path(tmp) / "flight", clock=clock)
        finally:
            fleet.stop()
    r = run.result.metrics
    st = run.station
    video = st.get("video", [])
    rates = [v["bytes_per_s"] for v in video if v["bytes_per_s"] is not None]
    return {
        "seed": seed,
        "camera": camera,
        "min_clearance": r["min_clearance"],
        "inside_steps": r["inside_steps"],
        "path": r["path_length_total"],
        "rms_final": r["formation_rms_final"],
        "detected": r.get("perception_spheres_detected"),
        "false_per_100": r.get("perception_false_alarms_per_100_frames"),
        "false_tracks_per_100": r.get("perception_false_alarm_tracks_per_100_frames"),
        "rate_min": min(rates, default=None),
        "rate_max": max(rates, default=None),
        "dropped": sum(v["corrupt"] + v["lost"] + v["late"] + v["unmatched"] for v in video),
        "processed": sum(v["processed"] for v in video),
        "stalls": len(st.get("video_stalls", [])),
        "wall": time.perf_counter() - t0,
    }


def _f(x, fmt=".2f") -> str:
    return "n/a" if x is None else format(x, fmt)


def table(rows: list[dict]) -> str:
    known = {r["seed"]: r for r in rows if not r["camera"]}
    lines = [
        "| seed | least body clearance [m] | inside steps | path [m] | path known [m] | ratio "
        "| final RMS [m] | spheres detected | false obstacles / 100 frames | false track-frames "
        "/ 100 frames | video [B/s] per vehicle (min-max) | frames processed | frames dropped "
        "| stalls | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if not r["camera"]:
            continue
        k = known.get(r["seed"])
        ratio = r["path"] / k["path"] if k else None
        lines.append(
            f"| {r['seed']} | {_f(r['min_clearance'], '.3f')} | {r['inside_steps']} | "
            f"{r['path']:.2f} | {_f(k and k['path'])} | {_f(ratio, '.3f')} | "
            f"{_f(r['rms_final'], '.3f')} | {_f(r['detected'], 'd')} | "
            f"{_f(r.get('false_tracks_per_100'))} | "
            f"{_f(r['false_per_100'])} | {_f(r['rate_min'], '.0f')}-{_f(r['rate_max'], '.0f')} "
            f"| {r['processed']} | {r['dropped']} | {r['stalls']} | {r['wall']:.0f} |"
        )
    return "\n".join(lines)


def write(out: str, rows: list[dict], commit: str, total: int, delay: float = 0.0) -> None:
    """The page for the flights done so far."""
    cmd = " ".join(["PYTHONPATH=src python", "benchmarks/bench_station_camera.py", *sys.argv[1:]])
    done = "" if len(rows) == total else f"**Partial: {len(rows)} of {total} flights done.**"
    cams = [r for r in rows if r["camera"]]
    known = {r["seed"]: r for r in rows if not r["camera"]}
    ratios = [r["path"] / known[r["seed"]]["path"] for r in cams if r["seed"] in known]
    inside = sum(r["inside_steps"] > 0 for r in cams)
    text = "\n".join([
        "# Cameras through the station: `formation-camera` over the video links",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}  ",
        f"Commit: `{commit}`",
        "",
        done,
        "",
        "Six simulated vehicles (quadrotor cascade) each with a 160 x 120, 30 fps camera whose "
        "frames go on a UDP port of their own; the station assembles them, matches them with "
        "each vehicle's ATTITUDE and LOCAL_POSITION_NED by time_boot_ms, runs the detector "
        "and tracker, and the FMOA guidance avoids only the merged confirmed spheres. The "
        "same seed flown with the spheres known is the path's reference. One process, one "
        "lockstep clock. The video rate documented for this camera is "
        f"{byte_rate(160, 120, 30.0):.0f} B/s (`flocking.mavlink.video.byte_rate`). Frames "
        "dropped: lost, late, corrupt or unmatched with the telemetry, over all six links "
        "(the frames of preflight, before the station has found the vehicles, are not "
        "counted). False obstacles: confirmed tracks that matched no true sphere (within "
        "max(0.6 m, R)), per 100 frames processed, the issue's count (at most 5 in scenes "
        "with obstacles); false track-frames: the same tracks counted once per frame they "
        "stayed confirmed. The frame's attitude is ATTITUDE's (10 Hz) interpolated by its body "
        f"rates. Added video delay (`perception.delay`): {delay * 1000:.0f} ms. Wall time on "
        "this shared two-core machine.",
        "",
        f"Flights with a body inside a true sphere: {inside} of {len(cams)}; largest path / "
        f"known: {_f(max(ratios, default=None), '.3f')} (bound {BOUND}).",
        "",
        table(rows),
        "",
    ])  # fmt: skip
    Path(out).write_text(text)


def main() -> None:
    """Fly the seeds, write the page."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--delay", type=float, default=0.0, help="perception.delay [s]")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" /
                                         "results" / "station-camera.md"))  # fmt: skip
    args = ap.parse_args()
    commit = _commit()
    rows: list[dict] = []
    jobs = [(s, cam) for s in range(args.seeds) for cam in (False, True)]
    for seed, cam in jobs:
        rows.append(fly(seed, cam, args.delay))
        print(rows[-1], flush=True)
        write(args.out, rows, commit, len(jobs), args.delay)
    print(Path(args.out).read_text())


if __name__ == "__main__":
    main()
