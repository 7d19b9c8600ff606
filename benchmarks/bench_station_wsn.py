"""The ground station on WSN positions: six simulated vehicles (one port each) relay their
ranges to the 23 nodes of the paper room; the station flies the built-in mission
six-sitl-wsn on its estimates and feeds them back as VISION_POSITION_ESTIMATE. The truth is
read in-process. Prints the time to formation (as the station saw it), the final formation
RMS in truth and as reported/estimated, the vehicles' EKF error, and the estimate rate.

    PYTHONPATH=src python benchmarks/bench_station_wsn.py [--plant quad|point] [--scale 1]
        [--clock wall|lockstep]
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import threading
import time
from dataclasses import replace

import matplotlib
import numpy as np

matplotlib.use("Agg")

from flocking.base.clock import LockstepClock, WallClock  # noqa: E402
from flocking.gcs.mission_file import VehicleEntry, load_mission  # noqa: E402
from flocking.gcs.station import fly_mission  # noqa: E402
from flocking.localization import builtin_layout, crlb_rmse  # noqa: E402
from flocking.mavlink.wsn_ranges import WsnConfig  # noqa: E402
from flocking.quad.vehicle_plant import PointMassPlant  # noqa: E402
from flocking.sitl.sim_vehicle import SimFleet, default_vehicle_plant, grid_positions  # noqa: E402


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plant", choices=["quad", "point"], default="quad")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument(
        "--clock", choices=["wall", "lockstep"], default="wall",
        help="one scaled wall clock for station and vehicles (as a user runs them), or one "
        "simulated lockstep clock (the figures without the scheduler)",
    )  # fmt: skip
    args = ap.parse_args()
    clock = WallClock(args.scale) if args.clock == "wall" else LockstepClock(args.scale)
    print(f"clock: {args.clock}, time x{args.scale:g}")
    ports = [free_port() for _ in range(6)]
    mission = load_mission("six-sitl-wsn")  # on free ports, at the time scale
    mission = replace(
        mission,
        vehicles=tuple(VehicleEntry(i + 1, f"udpin:127.0.0.1:{p}") for i, p in enumerate(ports)),
        station=replace(mission.station, time_scale=args.scale, status_every=0.0),
    )
    layout = builtin_layout("paper-room")
    fleet = SimFleet(
        [f"udpout:127.0.0.1:{p}" for p in ports], count=6,
        positions=grid_positions(6) + [2.0, 2.0, 0.0], time_scale=args.scale, clock=clock,
        plant=PointMassPlant() if args.plant == "point" else default_vehicle_plant(),
        wsn=WsnConfig(layout),
    ).start()  # fmt: skip
    samples, stop = [], threading.Event()

    def record():  # a snapshot every 0.02 s wall at the clock's scale, in mission time
        while not stop.is_set():
            samples.append(fleet.snapshot())
            clock.sleep_until(clock.now() + clock.from_wall(0.02))

    th = clock.start_thread(record, "benchmark recorder")
    t0 = time.monotonic()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run = fly_mission(mission, f"{tmp}/flight", clock=clock)
    finally:
        stop.set()
        clock.join(th)
        fleet.stop()
    wall = time.monotonic() - t0
    m, wsn = run.result.metrics, run.station["wsn"]
    goals = run.result.log.goals
    last = [s for s in samples if s.mode == ("GUIDED",) * 6][-1]  # just before LAND
    true_rms = float(np.sqrt(np.mean(np.sum((last.q - goals) ** 2, axis=1))))
    flying = [s for s in samples if s.mode == ("GUIDED",) * 6 and (s.q[:, 2] > 1.0).all()]
    ekf = np.sqrt(np.mean([np.sum((s.q_nav - s.q) ** 2, axis=1) for s in flying]))
    bound = float(np.sqrt(np.mean(crlb_rmse(layout.anchors, goals, 0.1) ** 2)))
    print(f"plant {args.plant}, time x{args.scale:g}, {wall:.1f} s wall")
    print(f"time to formation (station, tolerance 0.2 m): {m['time_to_formation']:.2f} s")
    print(f"final formation RMS: true {100 * true_rms:.2f} cm, reported (EKF) "
          f"{100 * m['formation_rms_final']:.2f} cm, estimated "
          f"{100 * m['formation_rms_final_estimated']:.2f} cm")  # fmt: skip
    print(f"vehicles' EKF vs truth in flight: {100 * ekf:.2f} cm RMS (bound at the slots "
          f"{100 * bound:.2f} cm)")  # fmt: skip
    print(
        f"estimates per vehicle [Hz, mission time]: "
        f"{np.round(wsn['estimate_hz_achieved'], 3).tolist()} (configured {wsn['rate']:g})"
    )
    print(
        f"setpoints sent [Hz]: {run.station['setpoint_hz_achieved']:.3f}; takeoff "
        f"{run.station['takeoff_time']:.1f} s, landing {run.station['landing_time']:.1f} s"
    )


if __name__ == "__main__":
    main()
