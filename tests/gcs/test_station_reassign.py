"""The ground station's third link-loss policy end to end: six simulated ArduCopters over
MAVLink, one radio dies mid-transit, the other five take new slots around the lost one's
sphere and form, then all land."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest
from stationtest import Background, mission_dict, wait_all_disarmed, wait_flying, wait_transit

from flocking.formation.metrics import formation_rms_series, lost_sphere_clearance
from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.station import fly_mission
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import free_udp_port

matplotlib.use("Agg")

CLOCK_SCALE = 5.0  # the missions' station.time_scale: wall-second timeouts alike
N = 6
SCALE = 5.0


def test_reassign_flies_the_remaining_five_into_formation_clear_of_the_lost_one(
    clock, fleets, tmp_path
):
    port = free_udp_port()
    fleet = fleets(f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=SCALE)
    # GUID_TIMEOUT at ArduCopter's default, 3 s, not the station's 0.5: the hard case, a lost
    # sphere grown by 3 s of flying on, which covers a vehicle when it appears
    d = mission_dict(
        [f"udpin:127.0.0.1:{port}"] * N, max_speed=0.5, on_loss="reassign", guid_timeout=3.0
    )
    # slots 4 m apart: room beside the lost vehicle's sphere, which with 3 s of flying on
    # reaches 0.4 + 0.5 x 3 + 0.5 m and more from where it was heard
    d["formation"]["L"] = 3.5
    # re-forming after the loss took 15-32 s (mission time): room for it and the 1 s hold (the
    # mission ends early once the formation is held)
    d["simulation"]["duration"] = 50.0
    mission = mission_from_dict(d, "test mission")
    bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
    wait_flying(fleet)
    wait_transit(fleet)
    fleet.vehicles[2].endpoint.stop()  # vehicle 3's radio dies
    run = bg.result(timeout=90.0)
    m, log = run.result.metrics, run.result.log
    assert run.station["lost"] == [3] and m["lost"] == [2]
    assert m["on_loss"] == "reassign" and len(m["reassigned_at"]) == 1
    # declared lost after lost_timeout: its sphere had grown to its cap at once. On the
    # lockstep clock the station looks at every setpoint period (10 Hz): at most 0.1 s late
    lost_timeout = mission.station.lost_timeout
    lost_event = next(e for e in run.station["events"] if e["what"] == "lost")
    assert lost_timeout < lost_event["silence"] <= lost_timeout + 0.1 + 1e-9
    ra = log.reassignments[0]
    assert list(ra.vehicles) == [0, 1, 3, 4, 5] and len(set(ra.slots)) == 5
    # the five held the new formation (stop_when_held) on what they reported
    assert log.t_reached is not None and log.t[-1] - log.t_reached >= mission.station.hold
    tr = run.result.trajectory
    k = tr.t <= log.t[-1]
    rms = formation_rms_series(tr.q[k][:, ra.vehicles], run.result.plan.slots[ra.slots])
    assert rms[-1] < run.result.plan.tolerance
    assert m["time_to_reformation"] is not None
    # the sphere appears at the declaration, already grown by 3 s of possible travel: a
    # vehicle it covers then is pushed out; none enters it afterwards, all end outside
    c = lost_sphere_clearance(tr.t, tr.q, log.t, log.q, log.lost_radius)[:, :, 2]
    c = c[log.t >= ra.t][:, ra.vehicles]
    assert (c[-1] > 0).all()
    # and no vehicle is ever inside it once out (the safety property itself, no allowance)
    for series in c.T:
        outside = np.flatnonzero(series >= 0)
        assert len(outside) and (series[outside[0] :] >= 0).all()
    assert m["collision_steps"] == 0
    # the station landed the five; the lost one landed by its own failsafe
    wait_all_disarmed(fleet, timeout=20)
    landed = {e["sysid"] for e in run.station["events"] if e["what"].endswith("-> LAND")}
    assert {1, 2, 4, 5, 6} <= landed
    assert any(text == "GCS Failsafe" for _, text in fleet.autopilots[2].events)
    # its sphere at full size: its radius + its last speed x GUID_TIMEOUT + braking + leash
    plan = run.result.plan
    assert plan.lost_coast == 3.0
    s0 = np.linalg.norm(tr.p[-1, 2])  # its last report, kept by the station
    cap = s0 * 3.0 + s0**2 / (2 * plan.max_accel) + plan.leash
    assert 0.2 < s0 < 1.0 and log.lost_radius[-1, 2] == pytest.approx(plan.lost_radius + cap)
