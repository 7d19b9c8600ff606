"""The station flying with cameras (issue 19, part 4): simulated vehicles render their frames
and send them on video links of their own; the station detects the spheres from them and the
guidance avoids only what it saw. In-process on the lockstep clock."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest
from stationtest import ORIGIN

from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.station import fly_mission
from flocking.perception.camera import CameraSpec
from flocking.perception.scene import Scene
from flocking.quad.vehicle_plant import PointMassPlant
from flocking.sitl.video import SimVideo
from mavtest import free_udp_port

matplotlib.use("Agg")
pytest.importorskip("cv2")

CLOCK_SCALE = 5.0
N = 3
SPHERE = ((4.2, 4.0, 2.0), 0.5)  # on the middle vehicle's path
STARTS = np.array([[1.0, 3.0, 0.0], [1.0, 4.0, 0.0], [1.0, 5.0, 0.0]])


def camera_mission(url_ports, video_ports, **station) -> dict:
    st = {
        "time_scale": CLOCK_SCALE, "setpoint_hz": 10.0, "telemetry_hz": 10.0,
        "link_rate": 1e6, "lost_timeout": 3.0, "on_loss": "hold", "loss_hold": 2.0,
        "takeoff_altitude": 2.0, "hold": 1.0, "status_every": 0.0, "discover_timeout": 10.0,
        "set_params": {"FS_GCS_ENABLE": 5}, "origin": list(ORIGIN),
    }  # fmt: skip
    st.update(station)
    return {
        "name": "camera-mission",
        "formation": {"table": "paper", "L": 2.0, "beta_deg": 30.0, "H0": 2.0,
                      "centre": [7.0, 4.0, 0.0], "heading_deg": 0.0},
        "vehicles": {"region": [[0.5, 2.5, 1.5], [1.5, 5.5, 2.5]]},
        "guidance": {"law": "fmoa", "max_speed": 1.0},
        "obstacles": {"spheres": [{"center": list(SPHERE[0]), "radius": SPHERE[1]}]},
        "perception": {"camera": "on", "margin": 0.3},
        "simulation": {"duration": 20.0, "tolerance": 0.15},
        "vehicle": [
            {"sysid": i + 1, "url": f"udpin:127.0.0.1:{p}", "video": f"127.0.0.1:{v}"}
            for i, (p, v) in enumerate(zip(url_ports, video_ports, strict=True))
        ],
        "station": st,
    }  # fmt: skip


def _setup(fleets, tmp_path, spheres=(SPHERE,), **station):
    ports = [free_udp_port() for _ in range(N)]
    vports = [free_udp_port() for _ in range(N)]
    cam = SimVideo(CameraSpec(), Scene.room(spheres=list(spheres)),
                   [("127.0.0.1", p) for p in vports], list(range(1, N + 1)),
                   np.random.default_rng(7))  # fmt: skip
    fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=N, positions=STARTS,
                   plant=PointMassPlant(), time_scale=CLOCK_SCALE, video=cam)  # fmt: skip
    mission = mission_from_dict(camera_mission(ports, vports, **station), "camera test", tmp_path)
    return fleet, cam, mission


def _true_clearance(result) -> float:
    q = result.trajectory.q
    c, r = np.asarray(SPHERE[0]), SPHERE[1]
    return float((np.linalg.norm(q - c, axis=2) - r - result.plan.body_radius).min())


@pytest.mark.slow
def test_the_station_sees_the_sphere_and_holds_a_vehicle_whose_video_stalls(
    clock, fleets, tmp_path
):
    """One flight (the cameras cost seconds of CPU per simulated second): the middle vehicle's
    path crosses the sphere, which only the cameras report; vehicle 3's transmitter stops for
    4 s of the transit."""
    from stationtest import Background, wait_transit

    fleet, cam, mission = _setup(fleets, tmp_path, video_timeout=1.0)
    bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
    wait_transit(fleet, moved=0.5, timeout=60.0)
    t_cut = clock.now()
    cam.sending[2] = False  # vehicle 3's transmitter stops for 4 s
    clock.sleep_until(t_cut + 4.0)
    cam.sending[2] = True
    run = bg.result(120.0)
    result, st = run.result, run.station
    # the sphere was seen: a confirmed estimate near the true one reached the guidance, and
    # every body kept clear of the true sphere
    m = result.metrics
    assert m["perception_camera"] == "on"
    assert m["perception_sphere_known_at"][0] is not None, m
    assert _true_clearance(result) > 0.0
    assert m["collision_steps"] == 0
    # the frames came over the video links, each vehicle's on its own port, none corrupt
    for i, v in enumerate(st["video"]):
        assert v["sysid"] == i + 1
        assert v["corrupt"] == v["foreign"] == v["mismatched"] == v["lost"] == 0
        # every frame processed but those of preflight (before the vehicle was found) and
        # at most the last few (waiting for telemetry when the station stopped)
        assert v["early"] > 0 and v["unmatched"] <= 2
        assert 0 <= v["frames"] - v["early"] - v["unmatched"] - v["processed"] <= 2
    for i in (0, 1):  # the links that never stopped carried the documented rate
        assert st["video"][i]["bytes_per_s"] == pytest.approx(30 * (160 * 120 + 28 * 14),
                                                              rel=0.05)  # fmt: skip
    links = {b["url"]: b["bytes_per_s"] for b in st["radio_budget"]}
    for v in mission.vehicles:  # the budget counted each video link
        assert links[f"video {v.video}"] == pytest.approx(30 * (160 * 120 + 28 * 14))
    # the stall: declared after video_timeout, vehicle 3 held where it was, the others flew on
    events = [(e["sysid"], e["what"]) for e in st["video_stalls"]]
    assert events == [(3, "video stalled"), (3, "video back")], st["video_stalls"]
    stalled, back = st["video_stalls"]
    assert 1.0 < stalled["silence"] < 1.2  # declared at the first guidance step past 1 s
    assert 2.5 < back["t"] - stalled["t"] < 3.5
    traj = result.trajectory
    during = (traj.t >= stalled["t"] + 1.5) & (traj.t <= back["t"])
    q = traj.q[during]
    assert during.sum() > 5
    off = np.linalg.norm(q[:, 2] - np.asarray(stalled["at"]), axis=1)
    assert off.max() < 0.3, off  # held where it was when the stall was declared
    assert np.linalg.norm(q[-1, 0] - q[0, 0]) > 0.3  # vehicle 1 flew on meanwhile
    saved = json.loads((tmp_path / "flight" / "metrics.json").read_text())
    assert saved["station"]["video_stalls"][0]["sysid"] == 3


def test_vehicles_without_video_are_refused_in_preflight(clock, fleets, tmp_path):
    from flocking.gcs.preflight import PreflightError

    ports = [free_udp_port() for _ in range(N)]
    vports = [free_udp_port() for _ in range(N)]
    fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=N, positions=STARTS,
           plant=PointMassPlant(), time_scale=CLOCK_SCALE)  # fmt: skip
    mission = mission_from_dict(
        camera_mission(ports, vports, discover_timeout=1.0), "camera test", tmp_path
    )
    with pytest.raises(PreflightError, match=r"no video from vehicles \[1, 2, 3\] on 127"):
        fly_mission(mission, tmp_path / "flight", clock=clock)
    assert not (tmp_path / "flight").exists()  # refused before anything was written
