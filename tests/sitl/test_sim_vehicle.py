"""Simulated ArduCopters driven by a plain pymavlink ground station over UDP loopback."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import ORIGIN, M, free_udp_port, settled_at

ALT = 2.0


def take_off(st, sysid, alt=ALT):
    st.set_origin(sysid)
    assert st.set_mode(sysid, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert st.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert st.command(sysid, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, alt) == M.MAV_RESULT_ACCEPTED


def land_and_disarm(st, sysids, seconds=15.0):
    for s in sysids:
        assert st.set_mode(s, "LAND") == M.MAV_RESULT_ACCEPTED
    st.pump(seconds, lambda: not any(st.armed(s) for s in sysids), "all disarmed")


def test_heartbeat_identifies_an_arducopter(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    hb = st.heartbeat_of(1)
    assert hb.type == M.MAV_TYPE_QUADROTOR
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert st.mode(1) == "STABILIZE"
    assert not st.armed(1)


def test_one_vehicle_guided_takeoff_goto_land(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", count=1)
    st.wait_vehicles([1])
    # indoors: no GUIDED (and no position telemetry) before the EKF origin is set
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_FAILED
    assert st.local(1) is None
    take_off(st, 1)
    assert st.mode(1) == "GUIDED" or st.pump(2, lambda: st.mode(1) == "GUIDED")
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.05), "takeoff altitude")
    assert abs(st.local(1).z + ALT) <= 0.05
    target = (2.0, -1.5, -2.5)
    st.position_target(1, target)
    st.pump(20, lambda: settled_at(st, 1, target, 0.05), "position target")
    land_and_disarm(st, [1])
    snap = fleet.snapshot()
    assert snap.q[0, 2] == pytest.approx(0.0, abs=1e-9)
    # landed below where it was flying (room x = East = NED y)
    np.testing.assert_allclose(snap.q[0, :2], [target[1], target[0]], atol=0.1)
    gp = st.latest[(1, "GLOBAL_POSITION_INT")]
    assert gp.lat == pytest.approx(
        ORIGIN[0] * 1e7 + target[0] / 6378137 * 180 / np.pi * 1e7, abs=200
    )


@pytest.mark.parametrize("topology", ["shared port", "port each"])
def test_six_vehicles_fly_their_own_setpoints(fleets, station_factory, topology):
    n = 6
    if topology == "shared port":
        port = free_udp_port()
        st = station_factory(f"udpin:127.0.0.1:{port}")
        fleet = fleets(f"udpout:127.0.0.1:{port}", count=n)
    else:
        ports = [free_udp_port() for _ in range(n)]
        st = station_factory([f"udpin:127.0.0.1:{p}" for p in ports])
        fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=n)
    ids = list(range(1, n + 1))
    st.wait_vehicles(ids)
    for s in ids:
        take_off(st, s)
    st.pump(5, lambda: all(st.local(s) for s in ids), "positions")
    home = {s: st.local(s) for s in ids}
    st.pump(
        15,
        lambda: all(settled_at(st, s, (home[s].x, home[s].y, -ALT), 0.05) for s in ids),
        "six at takeoff altitude",
    )
    # distinct targets; on a shared port every vehicle hears all six streams
    targets = {s: (0.5 * s, -1.0 * s, -1.0 - 0.25 * s) for s in ids}
    sent = 0
    for _ in range(5):
        for s in ids:
            st.position_target(s, targets[s])
            sent += 1
        st.pump(0.05)
    st.pump(25, lambda: all(settled_at(st, s, targets[s], 0.05) for s in ids), "six targets")
    for ap in fleet.autopilots:
        assert ap.setpoints_accepted == 5  # its own, never the other five's
    land_and_disarm(st, ids)
    assert not fleet.snapshot().armed.any()


def test_setpoint_for_another_system_moves_nothing(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=2)
    st.wait_vehicles([1, 2])
    take_off(st, 1)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.005), "takeoff")
    before = fleet.snapshot().q[0].copy()
    for _ in range(10):  # sent through vehicle 1's link, addressed to vehicle 2 and 7
        st.position_target(1, (5.0, 5.0, -3.0), target=2)
        st.position_target(1, (5.0, 5.0, -3.0), target=7)
        st.pump(0.02)
    st.pump(1.0)
    np.testing.assert_allclose(fleet.snapshot().q[0], before, atol=0.01)
    assert fleet.autopilots[0].setpoints_accepted == 0
    land_and_disarm(st, [1])


def test_arming_and_takeoff_rules(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    st.set_origin(1)
    takeoff = (M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, ALT)
    assert st.command(1, *takeoff) == M.MAV_RESULT_FAILED  # disarmed, STABILIZE
    assert st.set_mode(1, "LAND") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
    assert st.set_mode(1, "STABILIZE") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert st.command(1, *takeoff) == M.MAV_RESULT_FAILED  # armed, but not GUIDED
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, *takeoff) == M.MAV_RESULT_ACCEPTED
    st.pump(5, lambda: st.local(1) is not None and st.local(1).z < -0.5, "climbing")
    # no disarm in flight unless forced with the magic number
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_FAILED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == M.MAV_RESULT_ACCEPTED
    st.pump(2, lambda: not st.armed(1), "disarmed")


def test_every_command_is_acked_unsupported_ones_as_such(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    assert st.command(1, M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) == M.MAV_RESULT_UNSUPPORTED
    assert st.command(1, M.MAV_CMD_DO_PARACHUTE, 2) == M.MAV_RESULT_UNSUPPORTED
    assert st.command(1, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
    st.pump(2, lambda: (1, "AUTOPILOT_VERSION") in st.latest, "AUTOPILOT_VERSION")
    assert st.set_mode(1, "ACRO") == M.MAV_RESULT_UNSUPPORTED


def test_parameter_protocol(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, sysids=[7])
    st.wait_vehicles([7])
    mav = st.mav(7)
    mav.param_request_list_send(7, 1)
    params = {}

    def got_all():
        for m in st.history:
            if m.get_type() == "PARAM_VALUE":
                params[m.param_id] = m
        return params and len(params) == next(iter(params.values())).param_count

    st.pump(5, got_all, "all parameters")
    assert params["SYSID_THISMAV"].param_value == 7
    assert params["SYSID_MYGCS"].param_value == 255
    assert params["FS_GCS_ENABLE"].param_value == 0  # ArduCopter's default: no GCS failsafe
    assert params["FS_GCS_TIMEOUT"].param_value == 5
    assert params["GUID_TIMEOUT"].param_value == 3
    assert params["WPNAV_SPEED"].param_value == 1000
    assert sorted(m.param_index for m in params.values()) == list(range(len(params)))
    n0 = len(st.history)
    mav.param_set_send(7, 1, b"FS_GCS_ENABLE", 5, M.MAV_PARAM_TYPE_INT8)
    st.pump(5, lambda: any(m.get_type() == "PARAM_VALUE" for m in st.history[n0:]), "echo")
    assert st.latest[(7, "PARAM_VALUE")].param_value == 5
    n0 = len(st.history)
    mav.param_request_read_send(7, 1, b"FS_GCS_ENABLE", -1)
    st.pump(5, lambda: any(m.get_type() == "PARAM_VALUE" for m in st.history[n0:]), "read")
    assert st.latest[(7, "PARAM_VALUE")].param_value == 5


def test_message_interval_sets_rates_in_simulated_time(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, origin=ORIGIN)
    st.wait_vehicles([1])
    mid = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    assert st.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 50_000) == 0  # 20 Hz
    st.pump(0.3)
    n0 = len(st.history)
    st.pump(1.0)  # ten simulated seconds
    stamps = [m.time_boot_ms for m in st.history[n0:] if m.get_type() == "LOCAL_POSITION_NED"]
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000)
    assert rate == pytest.approx(20.0, rel=0.1)
    assert st.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, -1) == 0
    st.pump(0.3)
    n0 = len(st.history)
    st.pump(0.5)
    assert not [m for m in st.history[n0:] if m.get_type() == "LOCAL_POSITION_NED"]


def test_velocity_target_stops_after_guid_timeout_position_target_does_not(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    take_off(st, 1)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.05), "takeoff")
    t0 = fleet.now()
    st.position_target(1, (0, 0, 0), mask=3527, vel=(1.0, 0.0, 0.0))  # 1 m/s North, once
    st.pump(10, lambda: fleet.now() > t0 + 8.0)
    q = fleet.snapshot().q[0]
    # moved about GUID_TIMEOUT (3 s) x 1 m/s North (room y), then stopped
    assert 2.0 < q[1] < 4.5
    assert np.linalg.norm(fleet.snapshot().v[0]) < 0.05
    st.position_target(1, (-3.0, 0.0, -ALT))  # a position target is held indefinitely
    st.pump(20, lambda: settled_at(st, 1, (-3.0, 0.0, -ALT), 0.05), "position target")
    t1 = fleet.now()
    st.pump(10, lambda: fleet.now() > t1 + 6.0)
    assert settled_at(st, 1, (-3.0, 0.0, -ALT), 0.05)
    land_and_disarm(st, [1])


def test_brake_stops_and_rtl_comes_home_and_lands(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(
        f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, params={"RTL_ALT": 300}
    )
    st.wait_vehicles([1])
    take_off(st, 1)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.05), "takeoff")
    st.position_target(1, (0, 0, 0), mask=3527, vel=(0.0, 2.0, 0.0))
    st.pump(5, lambda: fleet.snapshot().q[0, 0] > 1.0, "moving East")
    assert st.set_mode(1, "BRAKE") == M.MAV_RESULT_ACCEPTED
    st.pump(5, lambda: np.linalg.norm(fleet.snapshot().v[0]) < 0.02, "stopped")
    assert fleet.snapshot().q[0, 0] < 2.5
    assert st.set_mode(1, "RTL") == M.MAV_RESULT_ACCEPTED
    st.pump(5, lambda: fleet.snapshot().q[0, 2] > 2.9, "RTL climb to RTL_ALT")
    st.pump(30, lambda: not st.armed(1), "RTL landed and disarmed")
    np.testing.assert_allclose(fleet.snapshot().q[0], [0.0, 0.0, 0.0], atol=0.1)


def test_gcs_failsafe_lands_when_the_station_goes_quiet(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", count=1, params={"FS_GCS_ENABLE": 5})
    st.wait_vehicles([1])
    take_off(st, 1)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.05), "takeoff")
    # the station stops; another system (id 200, not SYSID_MYGCS) keeps sending heartbeats
    st.heartbeats = False
    other = M.MAVLink(None, srcSystem=200, srcComponent=190)
    beat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    t0 = fleet.now()
    while st.mode(1) != "LAND":
        st.conns[0].write(beat.pack(other))
        st.pump(0.05)
        assert fleet.now() - t0 < 9.0, "no failsafe"
    ap = fleet.autopilots[0]
    (when,) = [t for t, text in ap.events if "GCS Failsafe" in text]
    assert 5.0 < when - ap.last_gcs_heartbeat <= 5.0 + 2 * fleet.dt  # FS_GCS_TIMEOUT
    assert ap.last_gcs_heartbeat <= t0  # the last one from the station, not from system 200
    st.pump(20, lambda: not st.armed(1), "landed and disarmed")
    assert fleet.snapshot().q[0, 2] == 0.0
    assert any("GCS Failsafe" in text for _, text in fleet.autopilots[0].events)


def test_no_gcs_failsafe_by_default(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    take_off(st, 1)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -ALT), 0.05), "takeoff")
    st.heartbeats = False
    t0 = fleet.now()
    st.pump(10, lambda: fleet.now() > t0 + 8.0)
    assert st.mode(1) == "GUIDED" and st.armed(1)  # keeps flying on a dead link
    st.heartbeats = True
    land_and_disarm(st, [1])


def test_garbage_bytes_are_ignored(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st.wait_vehicles([1])
    rng = np.random.default_rng(3)
    for _ in range(50):
        junk = rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
        st.conns[0].write(b"\xfd" + junk)  # MAVLink 2 start byte, then noise
        st.conns[0].write(junk)
    st.pump(0.3)
    assert fleet.vehicles[0].rejected > 0
    st.set_origin(1)
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert fleet.vehicles[0].endpoint.alive


def test_auto_disarm_on_the_ground(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, origin=ORIGIN)
    st.wait_vehicles([1])
    assert st.set_mode(1, "GUIDED") == 0
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    t0 = fleet.now()
    st.pump(2, lambda: st.armed(1), "armed heartbeat")
    st.pump(3, lambda: not st.armed(1), "auto disarm")
    assert fleet.now() - t0 == pytest.approx(10.0, abs=1.5)  # DISARM_DELAY


def test_tcp_vehicle_serves_a_station(fleets, station_factory):
    from mavtest import free_tcp_port

    port = free_tcp_port()
    fleet = fleets(f"tcpin:127.0.0.1:{port}", plant=PointMassPlant(), count=1, origin=ORIGIN)
    st = station_factory(f"tcp:127.0.0.1:{port}")
    st.wait_vehicles([1])
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert fleet.snapshot().armed[0]


def test_a_turned_room_reports_ned_through_the_one_conversion(fleets, station_factory):
    """Room x-axis pointing North (yaw 90 deg): a vehicle at room (3, 1, 0) is NED (3, -1, 0);
    a NED target (0, 2, -2) is room (0, -2, 2)."""
    from flocking.mavlink.frames import RoomFrame

    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(
        f"udpout:127.0.0.1:{port}",
        plant=PointMassPlant(),
        count=1,
        positions=[[3.0, 1.0, 0.0]],
        room=RoomFrame(yaw=np.pi / 2),
        origin=ORIGIN,
    )
    st.wait_vehicles([1])
    st.pump(2, lambda: st.local(1) is not None, "position")
    np.testing.assert_allclose([st.local(1).x, st.local(1).y, st.local(1).z], [3, -1, 0], atol=1e-6)
    take_off(st, 1)
    st.position_target(1, (0.0, 2.0, -2.0))
    st.pump(20, lambda: settled_at(st, 1, (0.0, 2.0, -2.0), 0.05), "target")
    np.testing.assert_allclose(fleet.snapshot().q[0], [0.0, -2.0, 2.0], atol=0.06)
    # facing the room's x-axis (North) is NED yaw 0
    assert abs(st.latest[(1, "ATTITUDE")].yaw) < 1e-6
    land_and_disarm(st, [1])
