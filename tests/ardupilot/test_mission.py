"""The whole formation mission on six real ArduCopter SITL instances, outdoors: each one's
GPS sets its own EKF origin, the station reads the six origins and flies them in one room
frame (no ``station.origin``). Checked on what the vehicles report and on SITL's true
positions (SIM_STATE on a second link, which the station never sees)."""

from __future__ import annotations

import numpy as np
import pytest
from arducopter_sitl import SPACING, TrueTrack
from missions import fleet_mission

from flocking.gcs.station import fly_mission
from flocking.quad.params import preset

pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
N = 6


def true_at(track, fleet, room_origin, wall):
    """(n, 3) true room positions [m] at wall time ``wall`` (nearest SIM_STATE)."""
    out = []
    for inst in fleet.instances:
        t, q = track.room_positions(inst.sysid, room_origin)
        out.append(q[int(np.argmin(np.abs(t - wall)))])
    return np.array(out)


def test_six_arducopters_fly_the_formation_outdoors(outdoor_six, tmp_path):
    fleet = outdoor_six
    mission = fleet_mission(fleet)
    assert mission.station.origin is None
    track = TrueTrack(fleet).start()
    try:
        run = fly_mission(mission, tmp_path / "flight")
    finally:
        track.stop()
    m, log, fl = run.result.metrics, run.result.log, run.fleet
    room_origin = fleet.instances[0].home  # vehicle 1's EKF origin: its GPS fix at boot
    tol = mission.scenario.simulation.tolerance

    # the six frames: vehicle k's EKF origin is k * SPACING m East of vehicle 1's
    east = [-r.origin_ned[1] for r in fl.rooms]
    assert east == pytest.approx([k * SPACING for k in range(N)], abs=0.02)
    # on the ground before takeoff, each reported where SITL has it
    t0 = true_at(track, fleet, room_origin, fl.wall_of(0.0))
    q0 = np.array([fl.frames.q[0][i] for i in range(N)])
    assert np.abs(q0[:, :2] - t0[:, :2]).max() < 0.1

    assert run.station["lost"] == []
    assert log.t_reached is not None, "the formation was never held"
    assert m["formation_rms_final"] < tol  # the vehicles' reports (LOCAL_POSITION_NED)
    # in truth too: SITL's physics at the end of the hold, against the slots
    q_true = true_at(track, fleet, room_origin, fl.wall_of(log.t[-1]))
    rms_true = float(np.sqrt(np.mean(np.sum((q_true - log.goals) ** 2, axis=1))))
    assert rms_true < tol
    body = preset(mission.scenario.vehicles.preset).diameter
    assert m["min_separation"] > body
    walls, q_all = track.fleet_positions(room_origin)  # true separations, whole flight
    gaps = np.linalg.norm(q_all[:, :, None] - q_all[:, None, :], axis=-1)
    gaps[:, np.arange(N), np.arange(N)] = np.inf
    assert gaps.min() > body

    # landed and disarmed, in LAND, as the vehicles' own heartbeats say; on the ground in truth
    for h in fl.handles:
        assert not h.armed and h.mode == "LAND"
    assert np.abs(q_all[-1, :, 2]).max() < 0.1
    # every vehicle got the stream (the mission's setpoints, all of them to it)
    assert min(run.station["setpoints_sent"]) > 0
    assert (run.tlog.parent / "complete.json").is_file()
