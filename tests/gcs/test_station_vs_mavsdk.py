"""The ground station against vehicles it did not write: MAVSDK's C++ server side.

The station's own code (Link, StationLinks, VehicleHandle, preflight, MavlinkFleet, and
``fly_mission`` with ``fly_formation``) talks to autopilot components built on MAVSDK 4's
ActionServer, ParamServer, TelemetryServer and MavlinkDirectServer (``mavsdk_vehicle.py``).

Independent (MAVSDK's code decides and puts the bytes on the wire): discovery both ways (the
station by MAVSDK's heartbeat and its armed flag, MAVSDK of the station as a ground station);
the parameter protocol with MAVSDK's types (int32, float), its byte-wise encoding of integers,
its refusal (PARAM_ERROR) of a PARAM_SET of the wrong type, its ignoring of requests addressed
to another system on a shared port; COMMAND_ACK for arm, disarm (the force magic decoded by
MAVSDK), DO_SET_MODE (refused for a mode it does not allow), NAV_TAKEOFF (refused while the
vehicle's application does not allow one) and SET_MESSAGE_INTERVAL, addressed back to the
station; no ACK at all for a command MAVSDK does not serve (the station's retries and timeout);
LOCAL_POSITION_NED, ATTITUDE and EXTENDED_SYS_STATE as MAVSDK encodes them; every
SET_POSITION_TARGET_LOCAL_NED, COMMAND_LONG and SET_GPS_GLOBAL_ORIGIN the station sends,
decoded by MAVSDK's libmav (type_mask, frame, target ids, NED values, compared with the
station's .tlog) and filtered by target system; a second component (a MAVSDK camera component)
on a vehicle's system id.

Not independent (the test's code in ``mavsdk_vehicle.py``): flight-mode numbers (MAVSDK
speaks PX4's custom modes; a relay maps ArduCopter's GUIDED, LAND and RTL to PX4's OFFBOARD,
AUTO.LAND and AUTO.RTL both ways and any other mode to one MAVSDK refuses; no other byte is
changed); ArduCopter's takeoff rule (MAVSDK accepts a takeoff on an application flag,
whatever the state: the point mass climbs only armed and in GUIDED); the motion (a point mass,
disarmed on touching down); position only after the EKF origin; the GPS_GLOBAL_ORIGIN reply;
telemetry rates (MAVSDK acknowledges SET_MESSAGE_INTERVAL but publishes on demand). Not
covered here: ArduCopter's failsafes (FS_GCS_*, GUID_TIMEOUT), BRAKE, signing, link loss
(tested against the simulated vehicles only).

Skipped without MAVSDK-Python >= 4 (``make test`` installs it).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")
if not hasattr(mavsdk, "Mavsdk"):
    pytest.skip("needs the native MAVSDK binding (mavsdk>=4)", allow_module_level=True)

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk_vehicle import MavsdkVehicle  # noqa: E402
from stationtest import make_mission  # noqa: E402

from flocking.gcs import preflight  # noqa: E402
from flocking.gcs.link import Link, StationLinks  # noqa: E402
from flocking.gcs.mavlink_fleet import MavlinkFleet, attitude_quaternion, type_mask  # noqa: E402
from flocking.gcs.station import fly_mission  # noqa: E402
from flocking.gcs.vehicle_handle import (  # noqa: E402
    CommandRefused,
    CommandTimeout,
    ParamRefused,
)
from flocking.mavlink import param_codec  # noqa: E402
from flocking.mavlink.frames import RoomFrame  # noqa: E402
from flocking.mavlink.mav import TYPE_MASK_POS_VEL, TYPE_MASK_POSITION  # noqa: E402
from flocking.quad.setpoint import Setpoint  # noqa: E402
from mavtest import ORIGIN, M, free_udp_port  # noqa: E402

# realtime: the vehicles are MAVSDK's C++ server, whose timers are wall-clock: the station runs
# on the wall clock too, and the margins are wall seconds
pytestmark = pytest.mark.realtime

SCALE = 2.0  # MAVSDK's heartbeat and ACK timing are wall-clock: a mild speed-up only
FLIGHT_SCALE = 4.0


@pytest.fixture
def mavsdk_log():
    """MAVSDK's warnings and errors (its own log) while the test runs."""
    lines: list[tuple[str, str]] = []

    def keep(level, message, file, line):
        if level >= mavsdk.LogLevel.WARN:
            lines.append((level.name, message))
        return True  # not printed

    mavsdk.log_subscribe(keep)
    yield lines
    mavsdk.log_unsubscribe()


@pytest.fixture
def rig(mavsdk_log):
    """``rig(sysids, **kw)``: MAVSDK vehicles sending to one station port, and the station's
    started :class:`StationLinks` on it; everything is stopped afterwards."""
    made: list = []

    def make(sysids, heartbeat_period=0.2, **kw):
        port = free_udp_port()
        station = StationLinks([Link(f"udpin:127.0.0.1:{port}", heartbeat_period=heartbeat_period)])
        made.append(station.start())
        vehicles = [MavsdkVehicle(s, port, time_scale=SCALE, **kw) for s in sysids]
        made.extend(vehicles)
        return station, vehicles, f"udpin:127.0.0.1:{port}"

    yield make
    for thing in reversed(made):
        if isinstance(thing, MavsdkVehicle):
            thing.close()
            assert thing.error is None
        else:
            thing.stop()
            for link in thing.links:
                assert link.endpoint.error is None and not link.endpoint.alive


def wait(pred, seconds, what):
    end = time.monotonic() + seconds
    while not pred():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.01)


def _text(field) -> str:
    """A char[] field of a message the station built (bytes) or decoded (str)."""
    return field.decode() if isinstance(field, bytes) else field


def discovered(station, sysids):
    handles = station.wait_for(sysids, 10.0)
    for h in handles.values():  # discovered by the autopilot's heartbeat, as MAVSDK sends it
        assert h.heartbeat.type == M.MAV_TYPE_QUADROTOR
        assert h.heartbeat.autopilot == M.MAV_AUTOPILOT_GENERIC
    return handles


# --- MAVSDK vehicles ----------------------------------------------------------------------
def test_discovery_and_parameters_with_mavsdks_types(rig, mavsdk_log):
    station, (v,), _ = rig([3], int_params={"FS_GCS_ENABLE": 1})
    h = discovered(station, [3])[3]
    assert not h.armed and h.mode == "STABILIZE"
    # and MAVSDK discovered the station by its heartbeat: system 255, component 190, connected
    # (in its own time: the station may hear MAVSDK's heartbeat before MAVSDK hears the
    # station's, 0.2 s apart; seen empty once on a loaded machine)
    wait(lambda: any(g.is_connected() for g in v.sdk.get_systems()), 5.0, "MAVSDK's discovery")
    (gcs,) = v.sdk.get_systems()
    assert gcs.get_system_id() == 255 and gcs.component_ids() == [190]
    assert gcs.is_connected() and not gcs.has_autopilot()
    # MAVSDK puts integers in param_value byte-wise (PX4's way), with no capability flag
    assert h.param_encoding == param_codec.BYTEWISE
    assert h.param("SYSID_MYGCS") == 255.0
    assert h.param("FS_GCS_ENABLE") == 1.0
    assert h.param("FS_GCS_TIMEOUT") == 5.0
    assert h.param_types["SYSID_MYGCS"] == M.MAV_PARAM_TYPE_INT32
    assert h.param_types["FS_GCS_TIMEOUT"] == M.MAV_PARAM_TYPE_REAL32
    # set with the vehicle's own type and encoding: MAVSDK's side holds the value we meant
    assert h.set_param("FS_GCS_ENABLE", 5) == 5.0
    assert v.params.retrieve_param_int("FS_GCS_ENABLE") == 5
    assert h.set_param("FS_GCS_TIMEOUT", 2.5) == 2.5
    assert v.params.retrieve_param_float("FS_GCS_TIMEOUT") == 2.5
    assert not [m for m in mavsdk_log if "wrong type" in m[1]]
    # a PARAM_SET of another type is refused by MAVSDK (PARAM_ERROR), at once: one PARAM_SET
    # sent, none of the handle's retries
    assert h.retries > 0
    sent: list = []
    send = h.send
    h.send = lambda msg: (sent.append(msg), send(msg))[1]
    with pytest.raises(ParamRefused, match="FS_GCS_ENABLE"):
        h.set_param("FS_GCS_ENABLE", 1, param_type=M.MAV_PARAM_TYPE_REAL32)
    del h.send
    param_sets = [m for m in sent if m.get_type() == "PARAM_SET"]
    assert [(_text(m.param_id), m.param_type) for m in param_sets] == [
        ("FS_GCS_ENABLE", M.MAV_PARAM_TYPE_REAL32)
    ]
    assert v.params.retrieve_param_int("FS_GCS_ENABLE") == 5
    assert [m for m in mavsdk_log if "wrong type" in m[1]]


def test_a_second_component_on_the_system_id_is_not_the_vehicle(rig):
    station, (v,), url = rig([4])
    cfg = Configuration.create_with_component_type(ComponentType.CAMERA)
    cfg.system_id = 4
    camera = Mavsdk(cfg)
    try:
        camera.add_any_connection(f"udpout://127.0.0.1:{v.bridge.port}")
        h = discovered(station, [4])[4]
        h.set_origin(*ORIGIN)
        h.set_mode("GUIDED")
        h.arm()
        assert h.wait(lambda h: h.armed and h.mode == "GUIDED", 3.0)
        # two heartbeats of each component: the camera's (not armed, no mode) changes nothing
        wait(lambda: h.other_components.get(M.MAV_COMP_ID_CAMERA, 0) >= 2, 5.0, "the camera")
        seen = set()
        end = time.monotonic() + 2.2
        while time.monotonic() < end:
            seen.add((h.armed, h.mode, h.heartbeat.type))
            time.sleep(0.005)
        assert seen == {(True, "GUIDED", M.MAV_TYPE_QUADROTOR)}
        h.disarm(force=True)
    finally:
        camera.destroy()


def test_commands_are_acknowledged_by_mavsdk(rig):
    station, (v,), _ = rig([5])
    h = discovered(station, [5])[5]
    h.set_origin(*ORIGIN)
    assert v.origin == (int(ORIGIN[0] * 1e7), int(ORIGIN[1] * 1e7), int(ORIGIN[2] * 1e3))
    # MAVSDK refuses a takeoff while its application does not allow one
    v.action.set_allow_takeoff(False)
    with pytest.raises(CommandRefused, match="UNSUPPORTED"):
        h.takeoff(1.5, retries=0)
    v.action.set_allow_takeoff(True)
    h.set_mode("GUIDED")
    assert h.wait(lambda h: h.mode == "GUIDED", 3.0)
    with pytest.raises(CommandRefused):  # not a mode MAVSDK allows
        h.set_mode("ACRO", retries=0)
    h.arm()
    assert h.wait(lambda h: h.armed, 3.0)
    assert h.set_message_interval(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20.0).accepted
    h.takeoff(1.5)
    assert h.wait(lambda h: h.in_air, 5.0)
    wait(lambda: abs(h.latest["LOCAL_POSITION_NED"].z + 1.5) < 0.02, 10.0, "1.5 m")
    # a command MAVSDK does not serve gets no ACK: the station retries, then gives up
    with pytest.raises(CommandTimeout):
        h.command(M.MAV_CMD_DO_SET_HOME, 1, timeout=0.3, retries=2)
    h.land()
    assert h.wait(lambda h: not h.armed, 15.0)
    assert h.mode == "LAND"
    h.disarm(force=True)
    # what MAVSDK made of it: its callbacks, and the commands as libmav decoded them
    assert ("mode", "SUCCESS", mavsdk.plugins.action_server.FlightMode.OFFBOARD) in v.events
    assert ("mode", "SUCCESS", mavsdk.plugins.action_server.FlightMode.LAND) in v.events
    assert ("arm", "SUCCESS", True, False) in v.events
    assert [e[1] for e in v.events if e[0] == "takeoff"] == ["COMMAND_DENIED", "SUCCESS"]
    assert ("arm", "SUCCESS", False, True) in v.events  # the force magic, as MAVSDK read it
    home = [c for c in v.commands if c["command"] == M.MAV_CMD_DO_SET_HOME]
    assert [c["confirmation"] for c in home] == [0, 1, 2]
    assert all(c["_sender"] == (255, 190) and c["target_component"] == 1 for c in v.commands)
    takeoff = [c for c in v.commands if c["command"] == M.MAV_CMD_NAV_TAKEOFF]
    assert takeoff[-1]["param7"] == 1.5
    acks = [a for _, a in h._acks]
    assert acks and all((a.target_system, a.target_component) == (255, 190) for a in acks)


def test_preflight_refusals_come_from_mavsdk_served_params(rig):
    station, vehicles, url = rig([1, 2, 3], int_params={"FS_GCS_ENABLE": 0})
    vehicles[2].params.provide_param_int("SYSID_MYGCS", 254)
    handles = discovered(station, [1, 2, 3])
    off = make_mission([url] * 3, set_params={})
    with pytest.raises(preflight.PreflightError, match="FS_GCS_ENABLE is 0"):
        preflight.check_vehicle(handles[1], off)
    on = make_mission([url] * 3, set_params={"FS_GCS_ENABLE": 5})
    preflight.check_vehicle(handles[1], on)
    assert vehicles[0].params.retrieve_param_int("FS_GCS_ENABLE") == 5
    # the shared port carried vehicle 1's PARAM_SET to all: MAVSDK's other vehicles ignored it
    assert vehicles[1].params.retrieve_param_int("FS_GCS_ENABLE") == 0
    with pytest.raises(preflight.PreflightError, match="SYSID_MYGCS is 254"):
        preflight.check_vehicle(handles[3], on)
    preflight.check_ids(station, handles, 0.5)
    preflight.set_origin_and_check_position(handles[2], on, 3.0)
    preflight.set_rates(handles[2], 10.0)


def test_setpoints_and_telemetry_through_the_fleet(rig):
    # a climb far quicker than MAVSDK's heartbeat (1 Hz): takeoff must still end armed in GUIDED
    station, vehicles, _ = rig([1, 2], speed=20.0)
    handles = discovered(station, [1, 2])
    room = RoomFrame(yaw=0.3)
    for h in handles.values():
        h.set_origin(*ORIGIN)
        preflight.set_rates(h, 10.0)
    fleet = MavlinkFleet([handles[1], handles[2]], room, SCALE, setpoint_hz=10.0)
    try:
        fleet.takeoff(np.array([1.2, 1.6]), timeout=20.0)
        obs = fleet.observe()
        assert obs.ok.all()
        assert np.allclose(obs.q[:, 2], [1.2, 1.6], atol=0.05)
        for i, v in enumerate(vehicles):  # MAVSDK's LOCAL_POSITION_NED in the room frame
            assert np.allclose(obs.q[i], room.pos_to_room(v.state()[0]), atol=0.05)
        # MAVSDK's ATTITUDE (roll 2, pitch -3, yaw 30 degrees) as the station reads it
        att = fleet.frames.att[-1]
        want = attitude_quaternion(
            np.radians(2.0), np.radians(-3.0), room.yaw_to_room(np.radians(30.0))
        )
        assert np.allclose(np.abs(att @ want[0]), 1.0, atol=1e-6)
        goal = np.array([[0.5, 0.2, 1.2], [-0.4, 0.3, 1.6]])
        vel = np.array([[0.1, 0.0, 0.0], [0.0, -0.1, 0.05]])
        n0 = [len(v.setpoints) for v in vehicles]
        fleet.command(Setpoint(position=goal, velocity=vel))
        wait(lambda: all(v.setpoints_used > 5 for v in vehicles), 10.0, "setpoints used")
        for i, v in enumerate(vehicles):
            mine = [s for s in v.setpoints[n0[i] :] if s["target_system"] == v.sysid]
            got = mine[-1]
            assert got["type_mask"] == TYPE_MASK_POS_VEL
            assert got["coordinate_frame"] == M.MAV_FRAME_LOCAL_NED
            assert got["target_component"] == 1 and got["_sender"] == (255, 190)
            assert np.allclose([got["x"], got["y"], got["z"]], room.pos_to_ned(goal[i]), atol=1e-6)
            assert np.allclose(
                [got["vx"], got["vy"], got["vz"]], room.vec_to_ned(vel[i]), atol=1e-6
            )
            # one shared port: each vehicle's link carries the other's messages too, and
            # MAVSDK passes on only those addressed to it
            other = vehicles[1 - i].sysid
            assert v.bridge.targets.get(other, 0) > 5
            with v._lock:
                assert all(s["target_system"] == v.sysid for s in v.setpoints)
                assert v.setpoints_used == len(v.setpoints) - n0[i]
        n1 = [len(v.setpoints) for v in vehicles]
        fleet.hold()  # position only, where each vehicle is
        wait(
            lambda: all(len(v.setpoints) > n + 4 for v, n in zip(vehicles, n1, strict=True)),
            5.0,
            "hold",
        )
        for i, v in enumerate(vehicles):
            mine = [s for s in v.setpoints[n1[i] :] if s["target_system"] == v.sysid]
            assert mine and all(s["type_mask"] == TYPE_MASK_POSITION for s in mine)
        fleet.land(timeout=30.0)
        assert not any(v.state()[1] for v in vehicles)
    finally:
        fleet.stop()


def test_the_station_flies_the_formation_on_mavsdk_vehicles(mavsdk_log, tmp_path):
    """``flocking gcs``'s whole flight (fly_mission: discovery, preflight with set_params,
    origin, rates, GUIDED, arm, takeoff, fly_formation, land) on six MAVSDK vehicles
    sharing one port."""
    n = 6
    starts = [(0.0, 1.5 * k, 0.0) for k in range(n)]  # NED [m]
    port = free_udp_port()
    vehicles = []
    try:
        for k in range(n):
            # vehicle 4 has its own GUID_TIMEOUT (a float MAVSDK serves), which the station
            # overwrites with the mission's
            floats = {"GUID_TIMEOUT": 4.5} if k == 3 else {}
            vehicles.append(
                MavsdkVehicle(
                    k + 1, port, time_scale=FLIGHT_SCALE, start_ned=starts[k], float_params=floats
                )
            )
        mission = make_mission(
            [f"udpin:127.0.0.1:{port}"] * n, scale=FLIGHT_SCALE, discover_timeout=10.0
        )
        run = fly_mission(mission, tmp_path / "flight")
        fs_gcs = [v.params.retrieve_param_int("FS_GCS_ENABLE") for v in vehicles]
        guided = [v.params.retrieve_param_float("GUID_TIMEOUT") for v in vehicles]
    finally:
        for v in vehicles:
            v.close()
    assert fs_gcs == [5] * n  # the mission's set_params, as MAVSDK holds them
    # station.guid_timeout, written by preflight and read back
    assert guided == pytest.approx([mission.station.guid_timeout] * n)
    assert run.result.plan.lost_coast == pytest.approx(mission.station.guid_timeout)
    for v in vehicles:
        assert v.error is None
    result, mf = run.result, run.fleet

    assert result.log.t_reached is not None and not result.log.lost
    assert result.metrics["formation_rms_final"] < mission.scenario.simulation.tolerance
    first = np.searchsorted(mf.frames.arrays()["t"], result.log.t_start)
    assert np.abs(mf.frames.arrays()["q"][first][:, 2] - 1.5).max() < 0.05
    # down and disarmed, as MAVSDK holds it, in LAND
    for v in vehicles:
        p, armed, mode = v.state()
        assert not armed and mode == "LAND" and p[2] == 0.0
    # every setpoint the station sent (its .tlog, read back by pymavlink) reached its
    # vehicle's MAVSDK and no other, with the same fields as libmav decoded them
    sent = sent_setpoints(run.tlog)
    for i, v in enumerate(vehicles):
        assert all(s["target_system"] == v.sysid for s in v.setpoints)
        mine = {m.time_boot_ms: m for m in sent if m.target_system == v.sysid}
        assert len(mine) == mf.sent[i]
        assert len(v.setpoints) >= 0.95 * len(mine)
        for got in v.setpoints:
            m = mine[got["time_boot_ms"]]
            assert got["type_mask"] == m.type_mask and got["coordinate_frame"] == m.coordinate_frame
            assert np.allclose([got[k] for k in FIELDS], [getattr(m, k) for k in FIELDS], atol=1e-6)
        # position only (takeoff hold), then position, velocity and acceleration (guidance)
        assert {s["type_mask"] for s in v.setpoints} == {
            type_mask(True, False, False, False),
            type_mask(True, True, True, False),
        }


FIELDS = ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")


def sent_setpoints(tlog) -> list:
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    out = []
    try:
        while (m := log.recv_match(type="SET_POSITION_TARGET_LOCAL_NED")) is not None:
            out.append(m)
    finally:
        log.close()
    return out
