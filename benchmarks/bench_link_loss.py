"""Link loss, measured: a vehicle's radio dies mid-transit and the others re-form.

1. Simulated formation (`flocking formation`): formation-same-height, vehicle 2 lost at 3 s,
   seeds 0-4, `on_loss` reassign and hold: time to re-formation (from the loss until the RMS
   of the remaining five stays below 0.1 m) and final RMS, or how far the holding vehicles
   moved; the others' least clearance from the lost vehicle's sphere; collision frames. Then a
   grid: three scenarios, FMOA and CAPT, seeds 0-2, a loss at 2 s or 5 s.
2. The ground station over MAVLink: six simulated ArduCopters (point-mass plant, shared
   port, time x5, max_speed 0.5 m/s), `on_loss = "reassign"`, vehicle 3's radio stopped once
   the transit began; the paper formation with L = 2 m (slots 2.31 m apart) and 3.5 m.

    PYTHONPATH=src python benchmarks/bench_link_loss.py
"""

from __future__ import annotations

import socket
import tempfile
import time

import matplotlib
import numpy as np

matplotlib.use("Agg")

from bench_station import fly_and_cut_a_radio, make_clock  # noqa: E402 (benchmarks/, run as a script)
from flocking.formation.builtin_scenarios import load_formation  # noqa: E402
from flocking.formation.metrics import lost_sphere_clearance  # noqa: E402
from flocking.formation.run import run_formation  # noqa: E402
from flocking.gcs.mission_file import mission_from_dict  # noqa: E402

SCALE = 5.0


def _fmt(x, unit="", digits=2):
    return "never" if x is None else f"{x:.{digits}f}{unit}"


def simulated() -> None:
    for policy in ("reassign", "hold"):
        for seed in range(5):
            s = load_formation(
                "formation-same-height",
                [f"faults.on_loss={policy}", "faults.lose=[{vehicle = 2, at = 3.0}]"],
                seed,
            )
            t0 = time.perf_counter()
            r = run_formation(s)
            wall = time.perf_counter() - t0
            m, tr = r.metrics, r.trajectory
            if policy == "reassign":
                what = (
                    f"re-formed {_fmt(m['time_to_reformation'], ' s')} after the loss, "
                    f"final RMS {100 * m['formation_rms_final']:.2f} cm"
                )
            else:
                k = np.searchsorted(tr.t, 3.0 - 1e-9)
                others = [0, 1, 3, 4, 5]
                moved = np.linalg.norm(tr.q[k:, others] - tr.q[k, others], axis=2).max()
                what = f"the others moved at most {moved:.2f} m from where they were at the loss"
            print(
                f"{policy:8s} seed {seed}: {what}, least clearance from the lost sphere "
                f"{m['lost_sphere_min_clearance']:.2f} m (inside {m['lost_sphere_inside_steps']}), "
                f"collision frames {m['collision_steps']}, {wall:.1f} s wall"
            )


def grid() -> None:
    """Three scenarios (FMOA, and CAPT on the same-height one), seeds 0-2, vehicle ``seed``
    lost at 2 s or 5 s, 20 s flights: does every one re-form?"""
    times, finals = [], []
    for name, law in [("formation-same-height", "fmoa"), ("formation-same-height", "capt"),
                      ("formation-obstacle", "fmoa"), ("formation-layers", "fmoa")]:  # fmt: skip
        for seed in range(3):
            for at in (2.0, 5.0):
                s = load_formation(
                    name,
                    ["faults.on_loss=reassign", f"faults.lose=[{{vehicle = {seed}, at = {at}}}]",
                     "simulation.duration=20", f"guidance.law={law}"],
                    seed,
                )  # fmt: skip
                m = run_formation(s).metrics
                times.append(m["time_to_reformation"])
                finals.append(m["formation_rms_final"])
                assert m["collision_steps"] == 0 and m["lost_sphere_inside_steps"] == 0
    formed = [t for t in times if t is not None]
    print(
        f"grid: {len(formed)} of {len(times)} re-formed within the 20 s, time to re-formation "
        f"{min(formed):.2f}-{max(formed):.2f} s, final RMS at most {100 * max(finals):.2f} cm; "
        "no collision, never inside a lost sphere"
    )


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def station(out: str, L: float) -> None:
    port = free_port()
    d = {
        "name": "bench-reassign",
        "formation": {"table": "paper", "centre": [3.0, 3.0, 0.0], "L": L},
        "guidance": {"law": "fmoa", "rate": 20.0, "max_speed": 0.5},
        "simulation": {"duration": 40.0},
        "vehicle": [{"sysid": i + 1, "url": f"udpin:127.0.0.1:{port}"} for i in range(6)],
        "station": {"time_scale": SCALE, "link_rate": 1e6, "status_every": 0.0, "hold": 1.0,
                    "on_loss": "reassign", "set_params": {"FS_GCS_ENABLE": 5}},
    }  # fmt: skip
    mission = mission_from_dict(d, "benchmark")
    run = fly_and_cut_a_radio(mission, port, out, make_clock("wall", SCALE))
    m, log, tr = run.result.metrics, run.result.log, run.result.trajectory
    c = lost_sphere_clearance(tr.t, tr.q, log.t, log.q, log.lost_radius)[:, :, 2]
    c = c[log.t >= log.reassignments[0].t]
    inside_at_start = int((c[0] < 0).sum())
    final = float(np.nanmin(c[-1]))
    lost = [e for e in run.station["events"] if e["what"] == "lost"][0]
    print(
        f"station, L = {L:g} m: vehicle {lost['sysid']} lost after {lost['silence']:.3f} s "
        "of silence, "
        f"re-assigned {m['reassigned_at'][0]:.2f} s after the assignment; the five re-formed "
        f"{_fmt(m['time_to_reformation'], ' s')} later (mission time), final RMS "
        f"{100 * m['formation_rms_final']:.2f} cm, least clearance from the lost sphere "
        f"{m['lost_sphere_min_clearance']:.2f} m (its largest radius "
        f"{max(r for _, r in log.lost_sphere_list()):.2f} m; {inside_at_start} inside it when "
        f"it appeared; least clearance at the end {final:.2f} m), collision frames "
        f"{m['collision_steps']}"
    )


if __name__ == "__main__":
    simulated()
    grid()
    with tempfile.TemporaryDirectory() as tmp:
        for L in (2.0, 3.5):
            station(f"{tmp}/reassign-{L:g}", L)
