"""A vehicle whose MAVLink is MAVSDK's C++ server side, for testing the ground station against
an implementation this project did not write.

What MAVSDK does (its code, its wire bytes): the heartbeat (type, base_mode with the armed
flag, custom_mode), AUTOPILOT_VERSION, the parameter protocol (:class:`ParamServer`: PARAM_VALUE
with its own types and its byte-wise encoding, PARAM_SET type checks, PARAM_ERROR),
COMMAND_ACK for arm/disarm, DO_SET_MODE, NAV_TAKEOFF and SET_MESSAGE_INTERVAL
(:class:`ActionServer`, :class:`TelemetryServer`), the encoding of LOCAL_POSITION_NED, ATTITUDE
and EXTENDED_SYS_STATE, and the decoding (libmav, to JSON) of every message the station sends.

What this module adds, the minimum MAVSDK's server side leaves to an autopilot:

- :class:`ModeBridge`, a UDP relay that translates flight-mode numbers only: MAVSDK encodes
  modes as PX4 does (``custom_mode = main << 16 | sub << 24``) while the station speaks
  ArduCopter's (GUIDED 4, LAND 9). DO_SET_MODE's param2/param3 going in, the heartbeat's
  custom_mode coming out; every other byte passes untouched.
- the motion: a point mass integrated here (the motion is not under test);
- NAV_TAKEOFF's effect: MAVSDK's ActionServer acknowledges it by a flag the application sets
  (``set_allow_takeoff``, left on: it cannot follow ArduCopter's rule, armed and in GUIDED,
  because MAVSDK tells the application of an arm only after it has sent the arm's ACK, and
  the station sends its takeoff the moment that ACK arrives; with the flag set per state a
  takeoff is refused UNSUPPORTED in a race). The point mass climbs to param7 (which MAVSDK's
  callback does not pass) only when armed and in GUIDED;
- disarm once landed (``set_armed_state``: MAVSDK's heartbeat then says disarmed);
- replies MAVSDK has no server for: GPS_GLOBAL_ORIGIN after SET_GPS_GLOBAL_ORIGIN (sent with
  MavlinkDirectServer), telemetry at the rate SET_MESSAGE_INTERVAL asked for (MAVSDK's
  TelemetryServer acknowledges the interval but sends once per publish).
"""

from __future__ import annotations

import ctypes
import json
import threading
import time

import numpy as np
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.cmavsdk_loader import _cmavsdk_lib
from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes, FlightMode
from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer, MavlinkMessage
from mavsdk.plugins.param_server import ParamServer
from mavsdk.plugins.telemetry_server import (
    AngularVelocityBody,
    EulerAngle,
    LandedState,
    PositionNed,
    PositionVelocityNed,
    TelemetryServer,
    VelocityNed,
    VtolState,
)

from mavtest import M, UdpRelay

# PX4 custom mode (main mode, sub mode) <-> ArduCopter custom mode, for the modes the station
# uses; any other ArduCopter mode becomes PX4 main mode 0, which MAVSDK refuses
PX4_OF_COPTER = {4: (6, 0), 9: (4, 6), 6: (4, 5)}  # GUIDED=OFFBOARD, LAND=AUTO.LAND, RTL
COPTER_OF_PX4 = {(main << 16) | (sub << 24): c for c, (main, sub) in PX4_OF_COPTER.items()}
COPTER_OF_PX4[0] = 0  # MAVSDK's mode before any change: ArduCopter's STABILIZE
MODE_NAMES = {FlightMode.OFFBOARD: "GUIDED", FlightMode.LAND: "LAND"}

#: params as ArduCopter names them, served with MAVSDK's types (int32 or float)
DEFAULT_INT_PARAMS = {"FS_GCS_ENABLE": 0, "SYSID_MYGCS": 255, "SYSID_THISMAV": 1}
DEFAULT_FLOAT_PARAMS = {"FS_GCS_TIMEOUT": 5.0, "WPNAV_SPEED": 1000.0, "GUID_TIMEOUT": 3.0}

# not wrapped by mavsdk's Configuration: the heartbeat's MAV_TYPE (quadrotor, not generic)
_cmavsdk_lib.mavsdk_configuration_set_mav_type.argtypes = [ctypes.c_void_p, ctypes.c_int]


class ModeBridge(UdpRelay):
    """UDP relay between MAVSDK (``udpout`` to :attr:`port`) and the station's ``udpin`` port,
    rewriting flight-mode numbers only (see the module docstring)."""

    name = "mode bridge"

    def __init__(self, station_port: int):
        super().__init__(station_port)
        self.rewritten = 0
        self.targets: dict[int, int] = {}  # target_system of the messages relayed to MAVSDK
        self._parser = M.MAVLink(None)
        self._parser.robust_parsing = True
        self._codec = M.MAVLink(None)
        self._start()

    def _repack(self, msg) -> bytes:
        self._codec.srcSystem, self._codec.srcComponent = (
            msg.get_srcSystem(),
            msg.get_srcComponent(),
        )
        self._codec.seq = msg.get_seq()
        self.rewritten += 1
        return msg.pack(self._codec)

    def _translate(self, data: bytes, to_station: bool) -> bytes:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except M.MAVError:
            return data
        if not msgs or any(m.get_type() == "BAD_DATA" for m in msgs):
            return data
        out = []
        for m in msgs:
            kind = m.get_type()
            if not to_station and hasattr(m, "target_system"):
                self.targets[m.target_system] = self.targets.get(m.target_system, 0) + 1
            if to_station and kind == "HEARTBEAT" and m.autopilot != M.MAV_AUTOPILOT_INVALID:
                m.custom_mode = COPTER_OF_PX4.get(m.custom_mode, 0xFFFF)
                out.append(self._repack(m))
            elif not to_station and kind == "COMMAND_LONG" and m.command == M.MAV_CMD_DO_SET_MODE:
                m.param2, m.param3 = map(float, PX4_OF_COPTER.get(int(m.param2), (0, 0)))
                out.append(self._repack(m))
            else:
                out.append(bytes(m.get_msgbuf()))
        return b"".join(out)

    def relay(self, data: bytes, to_station: bool, now: float) -> None:
        data = self._translate(data, to_station)
        if to_station:
            self.send_to_station(data)
        else:
            self.send_to_vehicles(data)


class MavsdkVehicle:
    """One MAVSDK autopilot component (system ``sysid``, component 1) flying a point mass.

    Parameters
    ----------
    sysid : int
    station_port : int
        The station's ``udpin`` port (reached through a :class:`ModeBridge`).
    time_scale : float
        Simulated seconds per wall second (the station's ``time_scale``).
    int_params, float_params : dict
        Parameters served by MAVSDK's ParamServer (int32 and float, as MAVSDK types them).
    start_ned : (3,) [m]
        Where the point mass stands.
    """

    def __init__(
        self,
        sysid: int,
        station_port: int,
        time_scale: float = 1.0,
        int_params: dict | None = None,
        float_params: dict | None = None,
        start_ned=(0.0, 0.0, 0.0),
        speed: float = 1.5,
        dt: float = 0.01,
    ):
        self.sysid = sysid
        self.scale = float(time_scale)
        self.speed = speed
        self.dt = dt
        self.bridge = ModeBridge(station_port)
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = sysid
        _cmavsdk_lib.mavsdk_configuration_set_mav_type(cfg._handle, M.MAV_TYPE_QUADROTOR)
        self.sdk = Mavsdk(cfg)
        cfg.destroy()
        self.sdk.add_any_connection(f"udpout://127.0.0.1:{self.bridge.port}")
        sc = self.sdk.server_component()
        self.action = ActionServer(sc)
        self.params = ParamServer(sc)
        self.telemetry = TelemetryServer(sc)
        self.direct = MavlinkDirectServer(sc)
        for name, v in {**DEFAULT_INT_PARAMS, "SYSID_THISMAV": sysid, **(int_params or {})}.items():
            self.params.provide_param_int(name, int(v))
        for name, v in {**DEFAULT_FLOAT_PARAMS, **(float_params or {})}.items():
            self.params.provide_param_float(name, float(v))
        self.action.set_armable(True, True)
        self.action.set_disarmable(True, True)
        self.action.set_allow_takeoff(True)
        modes = AllowableFlightModes(can_guided_mode=True, can_auto_land_mode=True)
        modes.can_auto_rtl_mode = True
        self.action.set_allowable_flight_modes(modes)

        self._lock = threading.Lock()
        self.p = np.array(start_ned, dtype=float)
        self.v = np.zeros(3)
        self.armed = False
        self.mode = "STABILIZE"
        self.target: np.ndarray | None = None  # NED position target
        self.target_v = np.zeros(3)
        self.takeoff_alt: float | None = None
        self._takeoff_request: tuple[float, float] | None = None  # param7 [m], wall time
        self.origin: tuple[int, int, int] | None = None
        self.intervals = {  # message id -> simulated seconds
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 0.25,
            M.MAVLINK_MSG_ID_ATTITUDE: 0.25,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
        }
        self._next_pub: dict[int, float] = {}
        self.events: list[tuple] = []  # what MAVSDK's callbacks reported
        self.commands: list[dict] = []  # COMMAND_LONGs as MAVSDK decoded them
        self.setpoints: list[dict] = []  # SET_POSITION_TARGET_LOCAL_NED as MAVSDK decoded them
        self.setpoints_used = 0
        self.sim_time = 0.0
        self.error: BaseException | None = None

        a = self.action
        a.subscribe_arm_disarm(lambda r, d, _: self._event("arm", r.name, d.arm, d.force))
        a.subscribe_flight_mode_change(lambda r, d, _: self._event("mode", r.name, d))
        a.subscribe_takeoff(lambda r, d, _: self._event("takeoff", r.name, d))
        self.direct.subscribe_message("COMMAND_LONG", lambda m, _: self._on_command(m))
        self.direct.subscribe_message(
            "SET_POSITION_TARGET_LOCAL_NED", lambda m, _: self._on_setpoint(m)
        )
        self.direct.subscribe_message("SET_GPS_GLOBAL_ORIGIN", lambda m, _: self._on_origin(m))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"mavsdk {sysid}", daemon=True)
        self._thread.start()

    # --- MAVSDK's callback thread: record, the vehicle thread acts ------------------------
    def _event(self, *what) -> None:
        with self._lock:
            self.events.append(what)
            kind, result = what[0], what[1]
            if result != "SUCCESS":
                return
            if kind == "arm":
                self.armed = bool(what[2])
                if not self.armed:
                    self.target, self.takeoff_alt = None, None
            elif kind == "mode":
                self.mode = MODE_NAMES.get(what[2], what[2].name)

    def _fields(self, m: MavlinkMessage) -> dict:
        f = json.loads(m.fields_json)
        f["_sender"] = (m.system_id, m.component_id)
        return f

    def _on_command(self, m: MavlinkMessage) -> None:
        f = self._fields(m)
        if f["target_system"] != self.sysid:
            return
        with self._lock:
            self.commands.append(f)
            if f["command"] == M.MAV_CMD_NAV_TAKEOFF:
                self._takeoff_request = (float(f["param7"]), time.monotonic())
            elif f["command"] == M.MAV_CMD_SET_MESSAGE_INTERVAL:
                us = f["param2"]
                self.intervals[int(f["param1"])] = us / 1e6 if us > 0 else float("inf")

    def _on_setpoint(self, m: MavlinkMessage) -> None:
        f = self._fields(m)
        with self._lock:
            self.setpoints.append(f)
            if (
                f["target_system"] != self.sysid
                or f["coordinate_frame"] != M.MAV_FRAME_LOCAL_NED
                or not (self.armed and self.mode == "GUIDED")
            ):
                return
            mask = f["type_mask"]
            if not mask & 0b111:
                self.target = np.array([f["x"], f["y"], f["z"]])
            self.target_v = (
                np.zeros(3) if mask & 0b111000 else np.array([f["vx"], f["vy"], f["vz"]])
            )
            self.setpoints_used += 1

    def _on_origin(self, m: MavlinkMessage) -> None:
        f = self._fields(m)
        if f["target_system"] != self.sysid:
            return
        with self._lock:
            self.origin = (f["latitude"], f["longitude"], f["altitude"])

    # --- the vehicle thread -----------------------------------------------------------
    def _run(self) -> None:
        try:
            sent_origin = None
            wall = time.monotonic()
            while not self._stop.wait(self.dt):
                now = time.monotonic()
                h = (now - wall) * self.scale
                wall = now
                with self._lock:
                    self._step(h)
                    origin = self.origin
                if origin is not None and origin != sent_origin:
                    self._send_origin(origin)
                    sent_origin = origin
                self._publish()
        except Exception as exc:  # handed to the test
            self.error = exc

    def _step(self, h: float) -> None:
        self.sim_time += h
        if self._takeoff_request is not None:  # the arm's callback may come a moment later
            alt, since = self._takeoff_request
            if self.armed and self.mode == "GUIDED":
                self.takeoff_alt, self.target, self._takeoff_request = alt, None, None
            elif time.monotonic() - since > 0.5:
                self.events.append(("takeoff ignored", alt))
                self._takeoff_request = None
        if not self.armed:
            self.v[:] = 0.0
            return
        if self.mode == "LAND":
            self.v = np.array([0.0, 0.0, 0.5])
        elif self.mode == "GUIDED" and self.takeoff_alt is not None and self.target is None:
            self.target = np.array([self.p[0], self.p[1], -self.takeoff_alt])
        if self.mode == "GUIDED" and self.target is not None:
            err = self.target - self.p
            v = self.target_v + 2.0 * err
            norm = np.linalg.norm(v)
            self.v = v if norm <= self.speed else v * (self.speed / norm)
            if np.linalg.norm(err) < 1e-3 and not self.target_v.any():
                self.v[:] = 0.0
                self.p = self.target.copy()
        elif self.mode != "LAND":
            self.v[:] = 0.0
        self.p = self.p + self.v * h
        if self.p[2] >= 0.0 and self.mode == "LAND":
            self.p[2], self.v[:] = 0.0, 0.0
            self.armed, self.target, self.takeoff_alt = False, None, None
            self.action.set_armed_state(False)

    def _send_origin(self, origin) -> None:
        lat, lon, alt = origin
        body = {"latitude": lat, "longitude": lon, "altitude": alt, "time_usec": 0}
        self.direct.send_message(
            MavlinkMessage("GPS_GLOBAL_ORIGIN", self.sysid, 1, 0, 0, json.dumps(body))
        )

    def _due(self, mid: int) -> bool:
        t = self.sim_time
        if t < self._next_pub.get(mid, 0.0):
            return False
        self._next_pub[mid] = t + self.intervals.get(mid, float("inf"))
        return True

    def _publish(self) -> None:
        with self._lock:
            p, v, armed = self.p.copy(), self.v.copy(), self.armed
            has_position = self.origin is not None
        if has_position and self._due(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            self.telemetry.publish_position_velocity_ned(
                PositionVelocityNed(PositionNed(*p), VelocityNed(*v))
            )
        if self._due(M.MAVLINK_MSG_ID_ATTITUDE):
            self.telemetry.publish_attitude(EulerAngle(2.0, -3.0, 30.0, 0), AngularVelocityBody())
        if self._due(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
            landed = LandedState.IN_AIR if armed and p[2] < -0.05 else LandedState.ON_GROUND
            if armed and self.takeoff_alt is not None and p[2] > -0.05:
                landed = LandedState.TAKING_OFF
            self.telemetry.publish_extended_sys_state(VtolState.UNDEFINED, landed)

    # --- the test's side ------------------------------------------------------------
    def state(self):
        with self._lock:
            return self.p.copy(), self.armed, self.mode

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sdk.destroy()
        self.bridge.close()
