"""The parts of WSN navigation without a network: the range message convention, the
vehicle's WSN tag, the fix's frames and covariance, the autopilot's external-navigation
parameters, and the estimator shared with the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flocking.base.clock import WallClock
from flocking.formation.localizer import Localizer, estimate_positions
from flocking.gcs.wsn_nav import covariance_field, position_covariance
from flocking.localization import RangingModel, builtin_layout
from flocking.mavlink.frames import RoomFrame
from flocking.mavlink.mav import new_codec
from flocking.mavlink.wsn_ranges import WsnConfig, message_size, ranges_message, ranges_of
from flocking.sitl.autopilot import CopterAutopilot
from flocking.sitl.param_store import ParamStore
from mavtest import M


def _wire(msg):
    """``msg`` packed and parsed back by pymavlink (MAVLink 2)."""
    return M.MAVLink(None).decode(bytearray(msg.pack(new_codec(3, 1))))


def test_ranges_cross_the_wire_with_dropped_ones_as_nan():
    r = np.array([1.25, np.nan, 7.5, 0.0, 3.0])
    back = _wire(ranges_message(12.5, r))
    assert back.time_usec == 12_500_000 and back.array_id == 5
    np.testing.assert_array_equal(ranges_of(back), r.astype(np.float32))
    assert message_size(23) == len(ranges_message(0.0, np.ones(23)).pack(new_codec(1, 1))) == 124
    with pytest.raises(ValueError, match="1 to 58"):
        ranges_message(0.0, np.ones(59))


def test_other_debug_arrays_are_not_ranges():
    other = M.MAVLink_debug_float_array_message(0, b"TEMP", 3, [1.0] * 58)
    assert ranges_of(_wire(other)) is None
    assert ranges_of(None) is None


def test_the_tag_measures_the_true_room_distances():
    room = RoomFrame(yaw=math.radians(30.0), origin_ned=(1.0, -2.0, 0.0))
    layout = builtin_layout("paper-room").with_sigma(1e-9)
    tag = WsnConfig(layout).tag(room, sysid=3)
    q = np.array([4.0, 3.0, 1.5])  # room
    want = np.linalg.norm(layout.anchors - q, axis=1)
    np.testing.assert_allclose(tag(room.pos_to_ned(q)), want, atol=1e-6)
    # each vehicle its own noise stream, reproducible from the seed
    noisy = WsnConfig(builtin_layout("paper-room"), seed=4)
    a, b = noisy.tag(room, 1)(np.zeros(3)), noisy.tag(room, 2)(np.zeros(3))
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(a, noisy.tag(room, 1)(np.zeros(3)))


def test_the_autopilot_sends_its_ranges_only_with_a_tag():
    ap = CopterAutopilot(1)
    mid = M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY
    assert ap._message(mid, 0.0) is None  # unsupported: SET_MESSAGE_INTERVAL refused
    ap.wsn = lambda p_ned: np.full(4, float(np.linalg.norm(p_ned)) + 1.0)
    assert ap._set_interval(mid, 1e5, 0.0) == M.MAV_RESULT_ACCEPTED  # 10 Hz
    sent = [m for k in range(11) for m in ap.telemetry(k * 0.1) if m.get_type().startswith("DEB")]
    assert len(sent) == 11 and list(ranges_of(_wire(sent[0]))) == [1.0] * 4


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, -120.0])
def test_a_fix_goes_to_ned_and_back(yaw_deg):
    """The fix's position both ways through the one conversion, and its covariance rotated
    with it: an error along the room's x-axis is an error along that axis's compass bearing."""
    room = RoomFrame(yaw=math.radians(yaw_deg), origin_ned=(0.5, 0.25, 0.0))
    q = np.array([3.0, 2.0, 1.5])
    ned = room.pos_to_ned(q)
    np.testing.assert_allclose(room.pos_to_room(ned), q, atol=1e-12)
    assert ned[2] == pytest.approx(-1.5)
    cov = np.diag([0.04, 0.0001, 0.0009])  # room [m^2], long along x
    c = covariance_field(cov, room)
    full = np.zeros((3, 3))
    full[np.triu_indices(3)] = [c[0], c[1], c[2], c[6], c[7], c[11]]
    full = full + np.triu(full, 1).T
    # the room's x-axis in NED: (north, east) = (sin yaw, cos yaw)
    yaw = math.radians(yaw_deg)
    x_ned = np.array([math.sin(yaw), math.cos(yaw), 0.0])
    assert x_ned @ full @ x_ned == pytest.approx(0.04)
    assert full[2, 2] == pytest.approx(0.0009)
    np.testing.assert_allclose(np.linalg.eigvalsh(full), [0.0001, 0.0009, 0.04], atol=1e-12)
    assert [c[k] for k in (15, 18, 20)] == [pytest.approx(math.pi**2)] * 3
    assert math.isnan(covariance_field(None, room)[0])


def test_the_covariance_is_the_bound_of_the_nodes_that_heard():
    layout = builtin_layout("paper-room")
    q = np.array([5.0, 4.0, 1.5])
    ranges = np.linalg.norm(layout.anchors - q, axis=1)
    ranges[:5] = np.nan
    J = np.zeros((3, 3))
    for a, r in zip(layout.anchors, ranges, strict=True):  # brute force, heard nodes only
        if np.isfinite(r):
            u = (q - a) / np.linalg.norm(q - a)
            J += np.outer(u, u) / 0.1**2
    cov = position_covariance(layout, q, ranges)
    np.testing.assert_allclose(cov @ J, np.eye(3), atol=1e-12)
    assert position_covariance(layout, q, np.full(23, np.nan)) is None


def test_viso_type_0_drops_the_fixes_until_a_reboot_and_baro_height_is_kept():
    params = {"EK3_SRC1_POSXY": 6, "EK3_SRC1_POSZ": 6, "VISO_TYPE": 0}
    ap = CopterAutopilot(1, ParamStore.defaults(**params), origin=(47.0, 8.0, 400.0))
    fix = M.MAVLink_vision_position_estimate_message(0, 1.0, 2.0, -0.5, 0, 0, 0)
    ap.handle(fix, 1.0)
    ap.observe(1.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert not ap.has_position and ap.extnav_t is None
    # VISO_TYPE 1 by PARAM_SET: stored and echoed, as ArduPilot does, but read at boot only
    set_viso = M.MAVLink_param_set_message(1, 1, b"VISO_TYPE", 1.0, M.MAV_PARAM_TYPE_INT8)
    (echo,) = ap.handle(set_viso, 1.0)
    assert echo.get_type() == "PARAM_VALUE" and echo.param_value == 1.0
    assert ap.params["VISO_TYPE"] == 1
    ap.handle(fix, 1.0)
    ap.observe(1.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
    assert not ap.has_position and ap.extnav_t is None  # still dropped
    ap.reboot()
    ap.handle(fix, 1.0)
    ap.observe(1.0, np.array([0.9, 2.1, -0.4]), np.zeros(3), np.zeros(3), np.zeros(3))
    assert ap.has_position
    np.testing.assert_allclose(ap.q, [1.0, 2.0, -0.5])  # the fix, all three axes
    ap.params.set("EK3_SRC1_POSZ", 1)  # height from the barometer (here: the true height)
    ap.observe(1.0, np.array([0.9, 2.1, -0.4]), np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(ap.q, [1.0, 2.0, -0.4])


def test_the_station_estimates_as_the_simulator_does():
    """One estimator for both: the simulator's Localizer and estimate_positions agree on the
    same ranges, and a failed estimate keeps the previous one (NaN without one)."""
    layout = builtin_layout("paper-room")
    q = np.array([[5.0, 4.0, 1.5], [2.0, 2.0, 0.2]])
    loc = Localizer(layout, "nls", 10.0, np.random.default_rng(7))
    got = loc.observe(0.0, q)
    rng = np.random.default_rng(7)
    from flocking.localization import simulate_ranges

    r = simulate_ranges(q, layout.anchors, layout.sigmas, RangingModel(), rng).ranges
    np.testing.assert_array_equal(estimate_positions("nls", layout, r), got)
    dead = np.full((2, 23), np.nan)
    np.testing.assert_array_equal(estimate_positions("nls", layout, dead, got), got)
    assert np.isnan(estimate_positions("lls", layout, dead)).all()


class _FakeHandle:
    def __init__(self):
        self.latest, self.sent = {}, []

    def send(self, msg):
        self.sent.append(msg)


class _PushedSource:
    """A RangeSource the test feeds one broadcast at a time."""

    def __init__(self):
        self.frame = None

    def start(self, i, rate):
        pass

    def latest(self, i):
        return self.frame


@pytest.mark.parametrize(
    ("source_hz", "used_ms"),
    [
        (10.0, list(range(0, 1200, 100))),
        (20.0, list(range(0, 600, 100))),
        (40.0, [0, 75, 175, 275]),
    ],
)
def test_the_navigator_estimates_at_most_at_its_rate(source_hz, used_ms):
    """Broadcasts stamped at ``source_hz`` (the source's clock): at 10 Hz every one becomes a
    VISION_POSITION_ESTIMATE in NED, a faster source is thinned to 10 Hz."""
    import time

    from flocking.gcs.range_source import RangeFrame
    from flocking.gcs.wsn_nav import WsnNavigator

    layout = builtin_layout("paper-room")
    room = RoomFrame(yaw=math.radians(20.0))
    q = np.array([5.0, 4.0, 1.5])
    ranges = np.linalg.norm(layout.anchors - q, axis=1)
    h, src = _FakeHandle(), _PushedSource()
    nav = WsnNavigator(layout, "lls", 10.0, room, WallClock(50.0)).attach([h], src)
    try:
        for k in range(12):
            stamp = int(k * 1e6 / source_hz)
            src.frame = RangeFrame(stamp, time.monotonic(), ranges)
            end = time.monotonic() + 5.0
            while nav.stamps[0] != stamp:
                assert time.monotonic() < end
                time.sleep(0.001)
            time.sleep(0.005)  # its estimate, if any, is sent
    finally:
        nav.stop()
    assert [m.usec // 1000 for m in h.sent] == used_ms  # one period apart, a quarter early ok
    fix = h.sent[0]
    np.testing.assert_allclose([fix.x, fix.y, fix.z], room.pos_to_ned(q), atol=1e-6)
    np.testing.assert_allclose(nav.estimates()[0][0], q, atol=1e-6)
