"""The mission indoors on six real ArduCopter SITL instances, as in the paper: GPS off
(GPS1_TYPE 0), EKF3 on external navigation (EK3_SRC1_POSXY/POSZ 6, VISO_TYPE 1 at boot), the
station's WSN estimates sent as VISION_POSITION_ESTIMATE, the ranges drawn from SITL's true
positions (SIM_STATE) with the project's ranging model. The vehicles take the station's EKF
origin (they have none of their own)."""

from __future__ import annotations

import numpy as np
import pytest
from arducopter_sitl import HOME, INDOOR_SPEEDUP, TrueTrack, read_param
from missions import fleet_mission
from test_mission import true_at
from true_ranges import TrueRanges

from flocking.gcs.station import fly_mission
from flocking.localization import builtin_layout, crlb_rmse

pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
N = 6
#: boot-time parameters of an indoor ArduCopter (the second defaults file)
INDOOR = {
    "GPS1_TYPE": 0,
    "VISO_TYPE": 1,
    "EK3_SRC1_POSXY": 6,
    "EK3_SRC1_POSZ": 6,
    "EK3_SRC1_VELXY": 0,
    "EK3_SRC1_VELZ": 0,
}
HOMES = [(2.0 + 2.0 * (k % 3), 1.5 + 2.0 * (k // 3)) for k in range(N)]  # room (x, y) [m]


def test_six_arducopters_fly_on_wsn_fixes_indoors(alone, arducopters, tmp_path):
    fleet = arducopters(  # not ready to arm until the fixes come
        N, ready=False, params=INDOOR, homes=HOMES, speedup=INDOOR_SPEEDUP
    )
    mission = fleet_mission(fleet, "six-sitl-wsn", origin=list(HOME), origin_wait=60.0)
    loc = mission.scenario.localization
    layout = builtin_layout(loc.layout).with_sigma(loc.sigma)
    track = TrueTrack(fleet).start()
    ranges = TrueRanges(track, layout, HOME, fleet.speedup)
    try:
        run = fly_mission(mission, tmp_path / "flight", range_source=ranges)
    finally:
        ranges.stop()
        track.stop()
    m, log, fl = run.result.metrics, run.result.log, run.fleet
    tol = mission.scenario.simulation.tolerance

    for inst in fleet.instances:  # the GPS is off (the parameter exists: it was taken)
        assert read_param(inst, "GPS1_TYPE") == 0
    for h in fl.handles:  # no GPS: the station's origin is theirs
        assert h.origin() == pytest.approx(HOME, abs=1e-6)
    assert run.station["lost"] == []
    assert log.t_reached is not None, "the formation was never held"
    assert m["formation_rms_final"] < tol  # the vehicles' EKF, fed by the fixes
    assert m["formation_rms_final_estimated"] < tol
    q_true = true_at(track, fleet, HOME, fl.wall_of(log.t[-1]))
    rmse = crlb_rmse(layout.anchors, log.goals, layout.sigmas)
    err = np.linalg.norm(q_true - log.goals, axis=1)
    assert np.all(err < 4.0 * rmse + 0.05), (err, rmse)  # as tests/gcs/test_station_wsn.py
    # ArduPilot's EKF flew on the fixes: its positions are near the truth, not off by metres
    q_rep = fl.frames.q[-1]
    assert np.linalg.norm(q_rep - q_true, axis=1).max() < 4.0 * rmse.max() + 0.1
    assert min(run.station["wsn"]["estimates_sent"]) > 0
    for h in fl.handles:
        assert not h.armed and h.mode == "LAND"
