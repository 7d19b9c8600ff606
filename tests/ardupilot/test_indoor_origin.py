"""An EKF origin taken by ArduCopter in the moment before its EKF starts is dropped when it
starts (a vehicle without GPS, booted seconds before the station: the indoor mission's last
instance, which then never had a home). The station's preflight sends it again once the vehicle
has a position (:func:`flocking.gcs.preflight.confirm_origin`), and ArduCopter keeps that one."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest
from arducopter_sitl import HOME, INDOOR_SPEEDUP
from test_mission_indoors import INDOOR

from flocking.gcs import preflight
from flocking.gcs.link import Link, StationLinks
from flocking.gcs.vehicle_handle import CommandTimeout
from flocking.mavlink.mav import mavlink

M = mavlink
pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
ORIGIN_SET = "EKF3 IMU0 origin set"
EKF_STARTED = "EKF3 IMU0 initialised"
RESEND = 0.1  # [s] wall between SET_GPS_GLOBAL_ORIGINs until ArduCopter takes one


def said(h, text: str) -> list[float]:
    """Mission times at which vehicle ``h`` sent STATUSTEXT ``text``."""
    return [t for t, _, msg in list(h.texts) if msg == text]


def test_an_origin_taken_before_the_ekf_started_is_dropped_and_preflight_sends_it_again(
    alone, arducopters
):
    fleet = arducopters(1, ready=False, params=INDOOR, speedup=INDOOR_SPEEDUP)
    inst = fleet.instances[0]
    station = StationLinks([Link(inst.url, heartbeat_period=1.0 / fleet.speedup)]).start()
    try:
        h = station.wait_for([inst.sysid], 30.0)[inst.sysid]
        lat, lon, alt = HOME
        set_origin = M.MAVLink_set_gps_global_origin_message(
            inst.sysid, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3))
        )
        end = time.monotonic() + 30.0
        while not said(h, ORIGIN_SET) and time.monotonic() < end:
            h.send(set_origin)  # from boot on, until ArduCopter takes it
            time.sleep(RESEND)
        assert said(h, ORIGIN_SET), "the origin was never taken"
        assert h.wait(lambda h: said(h, EKF_STARTED), 30.0), "its EKF never started"
        # the premise: taken before its EKF started (it takes one only a moment after boot)
        assert said(h, ORIGIN_SET)[0] < said(h, EKF_STARTED)[0], list(h.texts)
        with pytest.raises(CommandTimeout):  # dropped: a request is not answered
            h.request_origin(None, timeout=3.0)
        # the station's preflight sends it again: kept, and answered from then on
        mission = SimpleNamespace(station=SimpleNamespace(origin=HOME))
        assert preflight.confirm_origin(h, mission, 10.0) == pytest.approx(HOME, abs=1e-6)
        assert h.request_origin(None, timeout=3.0) == pytest.approx(HOME, abs=1e-6)
    finally:
        station.stop()
