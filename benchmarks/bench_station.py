"""The ground station's numbers: six simulated vehicles (point-mass plant, one shared port,
time x5) fly the paper formation through `flocking.gcs.station.fly_mission`; then a vehicle's
radio is stopped mid-transit. Prints the setpoint rate at each vehicle (simulated time), time
to formation, final RMS and the link-loss detection time.

    PYTHONPATH=src python benchmarks/bench_station.py [--clock wall|lockstep]

``--clock wall`` (the default): the station and the vehicles on one scaled wall clock, as a
user runs them; the figures then include what the machine's load does to the threads.
``--clock lockstep``: one simulated clock for all (flocking.base.clock.LockstepClock), the
same figures without the scheduler: what the station's logic achieves.
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import threading

import matplotlib
import numpy as np

matplotlib.use("Agg")

from flocking.base.clock import LockstepClock, WallClock  # noqa: E402
from flocking.gcs.mission_file import mission_from_dict  # noqa: E402
from flocking.gcs.station import fly_mission  # noqa: E402
from flocking.quad.vehicle_plant import PointMassPlant  # noqa: E402
from flocking.sitl.sim_vehicle import SimFleet  # noqa: E402

SCALE = 5.0
#: [deg, deg, m] the room's origin, sent as every vehicle's EKF origin (indoors: the simulated
#: vehicles have none of their own, and preflight refuses a mission without one for them)
ORIGIN = (47.3977, 8.5456, 488.0)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mission(port: int, **station):
    st = {"time_scale": SCALE, "link_rate": 1e6, "status_every": 0.0, "hold": 1.0,
          "set_params": {"FS_GCS_ENABLE": 5}, "origin": list(ORIGIN), **station}  # fmt: skip
    d = {
        "name": "bench",
        "formation": {"table": "paper", "centre": [3.0, 3.0, 0.0]},
        "guidance": {"law": "fmoa", "rate": 20.0, "max_speed": 1.0},
        "simulation": {"duration": 40.0},
        "vehicle": [{"sysid": i + 1, "url": f"udpin:127.0.0.1:{port}"} for i in range(6)],
        "station": st,
    }
    return mission_from_dict(d, "benchmark")


def arrivals(fleet):
    times = []
    for ap in fleet.autopilots:
        got, orig = [], ap._on_set_position_target_local_ned

        def wrapped(msg, now, orig=orig, ap=ap, got=got):
            n = ap.setpoints_accepted
            out = orig(msg, now)
            if ap.setpoints_accepted > n:
                got.append(now)
            return out

        ap._on_set_position_target_local_ned = wrapped
        times.append(got)
    return times


def make_clock(kind: str, scale: float = SCALE):
    """The one clock of a run: ``"wall"`` (scaled) or ``"lockstep"``."""
    return WallClock(scale) if kind == "wall" else LockstepClock(time_scale=scale)


def flight(out: str, clock) -> None:
    port = free_port()
    fleet = SimFleet(f"udpout:127.0.0.1:{port}", count=6, plant=PointMassPlant(),
                     time_scale=clock.time_scale, clock=clock).start()  # fmt: skip
    try:
        got = arrivals(fleet)
        run = fly_mission(mission(port), out, clock=clock)
    finally:
        fleet.stop()
    rates = [(len(t) - 1) / (t[-1] - t[0]) for t in map(np.asarray, got)]
    m = run.result.metrics
    print(f"setpoints at the vehicles [Hz]: {np.round(rates, 3).tolist()} (configured 10)")
    print(f"setpoints sent [Hz]: {run.station['setpoint_hz_achieved']:.3f}")
    print(f"time to formation: {m['time_to_formation']:.2f} s, final RMS "
          f"{100 * m['formation_rms_final']:.2f} cm")  # fmt: skip


def fly_and_cut_a_radio(mission, port: int, out: str, clock, vehicle: int = 2):
    """Fly ``mission`` with six simulated point-mass vehicles on ``port`` and stop vehicle
    ``vehicle``'s radio once the transit has begun (a vehicle 0.3 m from where it climbed
    to); the station's run. Everything on ``clock``."""
    fleet = SimFleet(f"udpout:127.0.0.1:{port}", count=6, plant=PointMassPlant(),
                     time_scale=clock.time_scale, clock=clock).start()  # fmt: skip
    result = {}
    th = threading.Thread(target=lambda: result.update(run=fly_mission(mission, out, clock=clock)))
    state = {"start": None}

    def transit_begun() -> bool:
        q = fleet.snapshot().q
        if state["start"] is None and (q[:, 2] > 1.45).all():
            state["start"] = q[:, :2].copy()
        start = state["start"]
        return start is not None and np.linalg.norm(q[:, :2] - start, axis=1).max() > 0.3

    try:
        with clock.participant("benchmark"):  # mission time holds until the radio is cut
            th.start()
            while not clock.wait_for(transit_begun, clock.now() + 0.1):
                pass
            fleet.vehicles[vehicle].endpoint.stop()
        th.join(120)
    finally:
        fleet.stop()
    return result["run"]


def loss(out: str, clock) -> None:
    port = free_port()
    run = fly_and_cut_a_radio(mission(port), port, out, clock)
    lost = [e for e in run.station["events"] if e["what"] == "lost"]
    print(f"link loss: vehicle {lost[0]['sysid']} declared lost after {lost[0]['silence']:.3f} s "
          "of silence (lost_timeout 3 s)")  # fmt: skip


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--clock", choices=["wall", "lockstep"], default="wall")
    args = ap.parse_args()
    print(f"clock: {args.clock}, time x{SCALE:g}")
    with tempfile.TemporaryDirectory() as tmp:
        flight(f"{tmp}/flight", make_clock(args.clock))
        loss(f"{tmp}/loss", make_clock(args.clock))
