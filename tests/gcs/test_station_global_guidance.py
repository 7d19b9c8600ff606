"""Global guidance through the ground station (issue 24): the station flies formations with the
formation's own guidance code, so ``[guidance] global = "per-agent"`` in a mission takes six
simulated vehicles over MAVLink round a wall to their slots (lockstep clock, in process)."""

from __future__ import annotations

import matplotlib
from stationtest import Background, mission_dict, wait_all_disarmed

from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.metrics import formation_rms_series
from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.station import fly_mission
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import free_udp_port

matplotlib.use("Agg")

CLOCK_SCALE = 5.0
N = 6
SCALE = 5.0
# on the ground in front of the built-in formation-wall's pocket (its wall at x = 3.6 m)
STARTS = [[x, y, 0.0] for x in (0.6, 2.0) for y in (1.0, 3.0, 5.0)]


def _wall_mission(port: int, mode: str):
    wall = load_formation("formation-wall").to_dict()
    d = mission_dict([f"udpin:127.0.0.1:{port}"] * N, max_speed=1.0)
    d["formation"] = wall["formation"]
    d["vehicles"] = {"region": wall["vehicles"]["region"], "min_separation": 1.4}
    d["obstacles"] = wall["obstacles"]
    d["guidance"].update({"global": mode, "resolution": 0.2, "margin": 1.5})
    d["simulation"]["duration"] = 40.0
    return mission_from_dict(d, "test mission")


def test_a_station_mission_with_global_guidance_goes_round_the_wall(clock, fleets, tmp_path):
    port = free_udp_port()
    fleet = fleets(
        f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=SCALE,
        positions=STARTS,
    )  # fmt: skip
    mission = _wall_mission(port, "per-agent")
    bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
    run = bg.result(timeout=120.0)
    m, log = run.result.metrics, run.result.log
    plan = run.result.plan
    assert plan.global_guidance == "per-agent"
    assert m["planning_s"] > 0 and len(log.paths) == N
    # held the formation on what the vehicles reported, and truly
    assert log.t_reached is not None
    tr = run.result.trajectory
    k = tr.t <= log.t[-1]
    rms = formation_rms_series(tr.q[k], log.goals)
    assert rms[-1] < plan.tolerance
    assert (tr.q[k][-1, :, 0] > 4.5).all()  # behind the wall
    assert m["collision_steps"] == 0 and m["inside_steps"] == 0
    wait_all_disarmed(fleet, timeout=20)
