"""What the station relies on, held against real ArduCopter: the same test functions run on a
``flocking sitl`` vehicle and on an ArduCopter SITL instance (the ``rig`` fixture, one vehicle
of each kind for the module, landed and disarmed between tests). A difference found here is
either fixed in ``flocking sitl`` or listed in docs/ardupilot.md with its reason."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vehicle_rig import KINDS, VehicleRig

from flocking.gcs.vehicle_handle import CommandRefused
from flocking.mavlink.mav import COPTER_MODES, MASK_YAW, MASK_YAW_RATE, TYPE_MASK_POSITION, mavlink
from flocking.sitl.param_store import DEFAULTS

M = mavlink
pytestmark = pytest.mark.realtime
TYPE_MASK_VELOCITY_ONLY = 0b0000_1101_1100_0111  # 3527: vx, vy, vz
TYPE_MASK_PVA = MASK_YAW | MASK_YAW_RATE  # 3072: position, velocity, acceleration
GUID_TIMEOUT = 3.0  # [s] both kinds' default


@pytest.fixture(
    scope="module",
    params=[KINDS[0], pytest.param(KINDS[1], marks=pytest.mark.ardupilot)],
)
def rig(request):
    instance = None
    if request.param == "arducopter":  # the last of the session's three
        instance = request.getfixturevalue("three_arducopters").instances[-1]
    r = VehicleRig(request.param, instance=instance)
    yield r
    r.close()


@pytest.fixture
def vehicle(rig):
    """The module's vehicle, on the ground and disarmed before and after each test."""
    rig.land_and_disarm()
    yield rig
    rig.land_and_disarm()


def test_mode_changes_are_acknowledged_and_unknown_modes_refused(vehicle):
    h = vehicle.handle
    assert h.set_mode("GUIDED").result == M.MAV_RESULT_ACCEPTED
    assert vehicle.wait(lambda r: r.handle.mode == "GUIDED", 2.0)
    bad = h.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99, check=False)
    assert bad.result == M.MAV_RESULT_FAILED
    assert h.mode == "GUIDED"


def test_arming_rules(vehicle):
    h = vehicle.handle
    h.set_mode("LAND")
    with pytest.raises(CommandRefused) as refused:  # LAND does not allow arming
        h.arm()
    assert refused.value.result == M.MAV_RESULT_FAILED
    h.set_mode("GUIDED")
    takeoff = h.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5, check=False)
    assert takeoff.result != M.MAV_RESULT_ACCEPTED  # not armed
    assert h.arm().result == M.MAV_RESULT_ACCEPTED
    assert vehicle.wait(lambda r: r.handle.armed, 2.0)
    assert h.disarm().result == M.MAV_RESULT_ACCEPTED  # on the ground: allowed


def test_takeoff_then_land_disarms_about_a_second_after_touchdown(vehicle):
    vehicle.take_off(1.5)
    assert vehicle.wait(lambda r: r.handle.in_air, 2.0)
    vehicle.handle.land()
    assert vehicle.wait(lambda r: not r.handle.armed, 30.0)
    # touchdown: the first report within 5 cm of where it took off, still, after the climb
    g = vehicle.ground_z
    ground = [t for t, lp in vehicle.history if -lp.z - g < 0.05 and abs(lp.vz) < 0.1]
    top = max(t for t, lp in vehicle.history if -lp.z - g > 1.0)
    touchdown = min(t for t in ground if t > top)
    disarmed = min(t for t, _, armed in vehicle.states if t > touchdown and not armed)
    assert 0.5 <= disarmed - touchdown <= 3.0, disarmed - touchdown


@pytest.mark.parametrize(
    "mask", [TYPE_MASK_POSITION, TYPE_MASK_PVA], ids=["position", "pos-vel-acc"]
)
def test_guided_position_targets_are_flown(vehicle, mask):
    vehicle.take_off(1.5)
    (x, y, z), _ = vehicle.position()
    goal = (x + 1.0, y - 0.5, -2.0)
    vehicle.stream(8.0, mask, p=goal)
    (x1, y1, z1), _ = vehicle.position()
    assert math.dist((x1, y1, z1), goal) < 0.1


@pytest.mark.parametrize("timeout", [GUID_TIMEOUT, 0.5], ids=["default", "station's"])
def test_velocity_target_stops_after_guid_timeout(vehicle, timeout):
    """Both kinds fly on a velocity target for GUID_TIMEOUT, at their default and at the
    value the station writes (``station.guid_timeout``); set back to the default after."""
    h = vehicle.handle
    assert h.set_param("GUID_TIMEOUT", timeout) == pytest.approx(timeout)
    try:
        vehicle.take_off(1.5)
        vehicle.stream(3.0, TYPE_MASK_VELOCITY_ONLY, v=(0.0, 0.5, 0.0))
        _, v = vehicle.position()
        assert v[1] == pytest.approx(0.5, abs=0.1)
        last = vehicle.now()
        assert vehicle.wait(lambda r: abs(r.position()[1][1]) < 0.05, timeout + 4.0)
        moving = [t for t, lp in vehicle.history if t > last and abs(lp.vy) > 0.4]
        flew_on = max(moving, default=last) - last  # it kept the velocity this long
        assert timeout - 0.5 <= flew_on <= timeout + 0.5, flew_on
    finally:
        h.set_param("GUID_TIMEOUT", GUID_TIMEOUT)


def test_message_interval_sets_the_rate_on_the_vehicle_clock(vehicle):
    vehicle.handle.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 4.0 * vehicle.speedup)
    start = vehicle.now() + 1.0
    vehicle.wait(lambda r: r.now() > start + 5.0, 8.0)
    t = np.array([t for t, _ in vehicle.history if t >= start])
    vehicle.handle.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10.0 * vehicle.speedup)
    assert np.median(np.diff(t)) == pytest.approx(1.0 / (4.0 * vehicle.speedup), rel=0.1)


def test_parameters_have_arducopters_types_and_defaults(vehicle):
    """flocking sitl's table (flocking.sitl.param_store.DEFAULTS) is the expectation: on the
    flocking sitl vehicle it checks the wire, on ArduCopter the table itself."""
    h = vehicle.handle
    for name, (default, ptype) in DEFAULTS.items():
        value = h.param(name)
        assert h.param_types[name] == ptype, name
        if name != "SYSID_THISMAV":
            assert value == pytest.approx(default), name


def test_a_gps_vehicle_keeps_its_own_ekf_origin(vehicle):
    h = vehicle.handle
    lat, lon, alt = h.request_origin(timeout=5.0)
    assert (lat, lon) == pytest.approx(vehicle.home[:2], abs=1e-6)  # where its GPS was
    h.send(M.MAVLink_set_gps_global_origin_message(h.sysid, 473000000, 85000000, 500000))
    assert h.request_origin(timeout=5.0)[:2] == pytest.approx((lat, lon), abs=1e-7)


def test_gcs_failsafe_lands_after_fs_gcs_timeout(vehicle):
    h = vehicle.handle
    h.set_param("FS_GCS_ENABLE", 5)
    try:
        vehicle.take_off(1.5)
        vehicle.link.heartbeats = False
        silent = vehicle.now()
        assert vehicle.wait(lambda r: r.handle.mode == "LAND", 10.0)
        landed_at = min(t for t, mode, _ in vehicle.states if t > silent and mode == "LAND")
        timeout = h.param("FS_GCS_TIMEOUT")
        # our last heartbeat came at most one period (1 s of its clock) before the silence,
        # and its mode shows at its next heartbeat (1 Hz)
        assert timeout - 1.2 <= landed_at - silent <= timeout + 1.2, landed_at - silent
    finally:
        vehicle.link.heartbeats = True
        vehicle.land_and_disarm()
        h.set_param("FS_GCS_ENABLE", 0)


def test_land_mode_number_is_arducopters(vehicle):
    assert COPTER_MODES["LAND"] == 9 and COPTER_MODES["GUIDED"] == 4


def test_rtl_climbs_to_rtl_alt_flies_home_and_lands(vehicle):
    h = vehicle.handle
    saved = {name: h.param(name) for name in ("RTL_ALT", "RTL_LOIT_TIME")}
    h.set_param("RTL_ALT", 300)  # [cm]: 3 m, above the 1.5 m it flies at
    h.set_param("RTL_LOIT_TIME", 1000)  # [ms]
    try:
        vehicle.take_off(1.5)
        (x0, y0, _), _ = vehicle.position()  # home: where it armed (a vertical takeoff)
        away = (x0 + 3.0, y0, -1.5 - vehicle.ground_z)
        vehicle.stream(6.0, TYPE_MASK_POSITION, p=away)
        start = vehicle.now()
        h.set_mode("RTL")
        assert vehicle.wait(lambda r: not r.handle.armed, 60.0), "RTL did not land and disarm"
        flown = [(t, lp) for t, lp in vehicle.history if t >= start]
        height = np.array([-lp.z - vehicle.ground_z for _, lp in flown])
        from_home = np.array([math.dist((lp.x, lp.y), (x0, y0)) for _, lp in flown])
        assert height.max() == pytest.approx(3.0, abs=0.25)  # climbed to RTL_ALT...
        top = int(np.argmax(height > 2.8))
        assert from_home[top] > 2.5  # ...before it flew home
        assert from_home[-1] < 0.5 and height[-1] < 0.1  # down at home
    finally:
        vehicle.land_and_disarm()
        for name, value in saved.items():
            h.set_param(name, value)
