"""The ground station's third link-loss policy end to end: six simulated ArduCopters over
MAVLink, one radio dies mid-transit, the other five take new slots around the lost one's
sphere and form, then all land."""

from __future__ import annotations

import matplotlib
import numpy as np
from mavtest import free_udp_port
from stationtest import Background, make_mission, wait_all_disarmed, wait_flying, wait_transit

from flocking.formation.metrics import formation_rms_series
from flocking.gcs.plant import PointMassPlant
from flocking.gcs.station import fly_mission

matplotlib.use("Agg")

N = 6
SCALE = 5.0


def test_reassign_flies_the_remaining_five_into_formation_clear_of_the_lost_one(fleets, tmp_path):
    port = free_udp_port()
    fleet = fleets(f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=SCALE)
    mission = make_mission([f"udpin:127.0.0.1:{port}"] * N, max_speed=0.5, on_loss="reassign")
    bg = Background(lambda: fly_mission(mission, tmp_path / "flight"))
    wait_flying(fleet)
    wait_transit(fleet)
    fleet.vehicles[2].endpoint.stop()  # vehicle 3's radio dies
    run = bg.result(timeout=90.0)
    m, log = run.result.metrics, run.result.log
    assert run.station["lost"] == [3] and m["lost"] == [2]
    assert m["on_loss"] == "reassign" and len(m["reassigned_at"]) == 1
    # declared lost after lost_timeout: its sphere had grown to its cap at once
    lost_event = next(e for e in run.station["events"] if e["what"] == "lost")
    assert 3.0 < lost_event["silence"] < 3.5
    ra = log.reassignments[0]
    assert list(ra.vehicles) == [0, 1, 3, 4, 5] and len(set(ra.slots)) == 5
    # the five held the new formation (stop_when_held) on what they reported
    assert log.t_reached is not None and log.t[-1] - log.t_reached >= mission.station.hold
    tr = run.result.trajectory
    k = tr.t <= log.t[-1]
    rms = formation_rms_series(tr.q[k][:, ra.vehicles], run.result.plan.slots[ra.slots])
    assert rms[-1] < run.result.plan.tolerance
    assert m["time_to_reformation"] is not None
    assert m["lost_sphere_inside_steps"] == 0 and m["lost_sphere_min_clearance"] > 0
    assert m["collision_steps"] == 0
    # the station landed the five; the lost one landed by its own failsafe
    wait_all_disarmed(fleet, timeout=20)
    landed = {e["sysid"] for e in run.station["events"] if e["what"].endswith("-> LAND")}
    assert {1, 2, 4, 5, 6} <= landed
    assert any(text == "GCS Failsafe" for _, text in fleet.autopilots[2].events)
    assert np.isfinite(log.lost_radius[-1, 2])
