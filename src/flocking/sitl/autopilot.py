"""ArduCopter's GUIDED-flight semantics for one simulated vehicle, without any I/O.

:class:`CopterAutopilot` answers MAVLink messages (mode changes, arming, takeoff, position
targets, parameters, message intervals, the EKF origin), decides which telemetry is due, and
turns its current target into a local-NED setpoint for the plant. Everything is in simulated
time (``now``, [s]). The facts it reproduces are ArduCopter 4.x's:

- modes STABILIZE, LOITER (idle: hold), GUIDED, LAND, RTL, BRAKE; GUIDED, LOITER, RTL and
  BRAKE need a position estimate, which indoors means an EKF origin (SET_GPS_GLOBAL_ORIGIN;
  a vehicle with GPS keeps its own and ignores it, as EKF3 does); a mode number ArduCopter
  does not have is refused with FAILED, one it has but not modelled here with UNSUPPORTED;
- arming only in GUIDED, LOITER or STABILIZE (unless forced with 21196), disarming in flight
  only when forced; MAV_CMD_NAV_TAKEOFF only in GUIDED and armed on the ground;
- SET_POSITION_TARGET_LOCAL_NED only for this system (or broadcast), only in GUIDED and
  airborne (a target during the takeoff replaces the takeoff, as in ArduCopter), honouring
  type_mask;
  velocity and acceleration targets stop after GUID_TIMEOUT (a position target with them stops
  where it had got to), position targets do not;
- the GCS failsafe: once a heartbeat from SYSID_MYGCS has been seen, FS_GCS_TIMEOUT without one
  while armed triggers FS_GCS_ENABLE's action (land for 4/5/7, RTL otherwise); FS_GCS_ENABLE 0
  (ArduCopter's default) keeps flying;
- LAND disarms once its land detector has felt the ground for 1 s (LAND_DETECT_TIME); a
  vehicle armed on the ground disarms after DISARM_DELAY;
- not ArduCopter's: a fault of the simulation's own threads (the vehicle's link, the
  physics) lands it, or disarms it on the ground (:meth:`CopterAutopilot.fault_failsafe`);
- position source EK3_SRC1_POSXY: 3 (GPS, or here any configured/sent origin) or 6 (external
  navigation): then a position estimate also needs VISION_POSITION_ESTIMATE or ODOMETRY within
  EXTNAV_TIMEOUT; the vehicle reports and flies its estimate (the last fix, dead-reckoned with
  the true velocity as the EKF would with its IMU), so a biased fix moves the real vehicle;
  losing it in flight for EKF_FAILSAFE_TIME lands it (FS_EKF_ACTION 1, ArduCopter's default);
  the fixes are used only with VISO_TYPE 1 (ArduPilot has no visual-odometry backend with
  VISO_TYPE 0, its default, and drops them); VISO_TYPE is read at boot only (ArduPilot's
  ``@RebootRequired``: a PARAM_SET is stored and echoed, and takes effect at the next boot,
  :meth:`CopterAutopilot.reboot`); the height is the fix's with EK3_SRC1_POSZ 6,
  else the barometer's (here: the true height);
- with a WSN tag (:attr:`CopterAutopilot.wsn`), the ranges the room's reference nodes
  measure to the vehicle, as DEBUG_FLOAT_ARRAY (:mod:`flocking.mavlink.wsn_ranges`), at the rate
  SET_MESSAGE_INTERVAL asks.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from flocking.mavlink import mav
from flocking.mavlink.ardupilot import BOOT_PARAMS, DEFAULT_RATES, SOURCE_EXTNAV, STREAMS
from flocking.mavlink.mav import COPTER_MODES, FORCE_MAGIC, mavlink
from flocking.mavlink.wsn_ranges import ranges_message
from flocking.sitl.param_store import ParamStore

M = mavlink
STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE = (
    COPTER_MODES[k] for k in ("STABILIZE", "GUIDED", "LOITER", "RTL", "LAND", "BRAKE")
)
SUPPORTED_MODES = {STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE}
NEEDS_POSITION = {GUIDED, LOITER, RTL, BRAKE}
ARMABLE_MODES = {STABILIZE, GUIDED, LOITER}

EARTH_RADIUS = 6378137.0  # [m]
LANDED_ALT = 0.05  # [m] above ground: touchdown
LANDED_VZ = 0.25  # [m/s]
LAND_DETECT_TIME = 1.0  # [s] ArduCopter's LAND_DETECTOR_TRIGGER_SEC: on the ground this long
EXTNAV_TIMEOUT = 0.5  # [s] an external fix older than this is no position estimate
EKF_FAILSAFE_TIME = 1.0  # [s] without a position estimate in flight: EKF failsafe


def _rot_yaw(yaw: float, v: np.ndarray) -> np.ndarray:
    """Rotate a body-frame (forward, right, down) vector by heading ``yaw`` into NED."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def _shaped_speed(dist: float, v_max: float, accel: float, dt: float) -> float:
    """Speed towards a goal ``dist`` away: at most v_max, and slow enough to stop on it when
    braking at ``accel`` in steps of ``dt``: ``v = -a dt / 2 + sqrt((a dt / 2)^2 + 2 a d)``
    (the discrete form of sqrt(2 a d)), and at most ``d / dt``."""
    h = 0.5 * accel * dt
    return min(v_max, -h + math.sqrt(h * h + 2.0 * accel * dist), dist / dt)


def shape_towards(
    p: np.ndarray, v: np.ndarray, goal: np.ndarray, limits: tuple, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of a kinematic target moving to ``goal`` (NED) under ArduCopter-like limits.

    Horizontal and vertical velocities each move towards the speed that still stops at the
    goal (:func:`_shaped_speed`), changing by at most ``accel * dt`` per step.

    Parameters
    ----------
    p, v : (3,) ndarray, NED [m], [m/s]
        The target's position and velocity.
    goal : (3,) ndarray, NED [m]
    limits : (v_xy, a_xy, v_up, v_down, a_z), [m/s], [m/s^2]
    dt : float, [s]

    Returns
    -------
    p, v, a : (3,) ndarray, the target's new position, velocity and acceleration
    """
    v_xy, a_xy, v_up, v_dn, a_z = limits
    d = goal - p
    dist_h = float(np.hypot(d[0], d[1]))
    want = np.zeros(3)
    if dist_h > 1e-9:
        want[:2] = d[:2] / dist_h * _shaped_speed(dist_h, v_xy, a_xy, dt)
    if abs(d[2]) > 1e-9:  # NED: negative z is up
        want[2] = math.copysign(_shaped_speed(abs(d[2]), v_dn if d[2] > 0 else v_up, a_z, dt), d[2])
    dv = want - v
    dv_h = dv[:2]
    n = float(np.hypot(*dv_h))
    if n > a_xy * dt:
        dv_h = dv_h * (a_xy * dt / n)
    dv_z = float(np.clip(dv[2], -a_z * dt, a_z * dt))
    v_new = v + np.array([dv_h[0], dv_h[1], dv_z])
    p_new = p + v_new * dt
    # never past the goal: a step that would cross it (horizontally or vertically) ends on it
    if np.dot(goal[:2] - p_new[:2], d[:2]) < 0.0:
        p_new[:2], v_new[:2] = goal[:2], 0.0
    if (goal[2] - p_new[2]) * d[2] < 0.0:
        p_new[2], v_new[2] = goal[2], 0.0
    if np.linalg.norm(goal - p_new) < 1e-4 and np.linalg.norm(v_new) < a_z * dt:
        return goal.copy(), np.zeros(3), (np.zeros(3) - v) / dt
    return p_new, v_new, (v_new - v) / dt


class CopterAutopilot:
    """One simulated ArduCopter's flight logic (thread-safe; all times simulated).

    Parameters
    ----------
    sysid : int
        MAVLink system id (also SYSID_THISMAV).
    params : ParamStore or None
        Parameters; ArduCopter defaults when None.
    home_ned : (3,) array_like, [m]
        Where the vehicle stands, in its local NED frame (ground level).
    origin : (lat_deg, lon_deg, alt_m) or None
        A configured EKF origin (as with GPS); indoors None until SET_GPS_GLOBAL_ORIGIN.
    """

    def __init__(
        self,
        sysid: int,
        params: ParamStore | None = None,
        home_ned=(0, 0, 0),
        origin: tuple[float, float, float] | None = None,
        yaw_ned: float = 0.0,
    ):
        self.sysid = sysid
        self.compid = M.MAV_COMP_ID_AUTOPILOT1
        self.params = params or ParamStore.defaults()
        self.params.set("SYSID_THISMAV", sysid)
        self.boot_params: dict[str, float] = {}
        self._read_boot_params()
        self.lock = threading.RLock()
        self.origin = origin
        self.gps = origin is not None  # a configured origin stands for a GPS with a 3D fix
        self.mode = STABILIZE
        self.armed = False
        self.airborne = False
        self.ground_d = float(home_ned[2])
        self.home = np.asarray(home_ned, dtype=float).copy()
        # the latest observation (NED) from the physics thread
        self.p = self.home.copy()
        self.v = np.zeros(3)
        self.euler = np.array([0.0, 0.0, yaw_ned])
        self.rates = np.zeros(3)
        # the commanded state handed to the plant (NED) and the target it moves to
        self.cmd_p = self.home.copy()
        self.cmd_v = np.zeros(3)
        self.cmd_a = np.zeros(3)
        self.cmd_yaw = yaw_ned
        self.cmd_yaw_rate = 0.0
        self.kind = "hold"  # hold | pos | posvel | vel | acc | takeoff | land | rtl
        self.goal = self.home.copy()
        self.goal_t = 0.0
        self.goal_v = np.zeros(3)
        self.goal_a = np.zeros(3)
        self.rtl_phase = "climb"
        self.rtl_loiter_until = 0.0
        self.last_target_t = 0.0
        self.guided_timed_out = False
        self.last_gcs_heartbeat: float | None = None
        self.gcs_failsafe = False
        self.ground_since: float | None = None
        self.touch_since: float | None = None  # [s] the land detector has felt the ground
        self.rates_hz = dict(DEFAULT_RATES)
        self.next_due: dict[int, float] = {}
        self.pending: list = []  # messages to send at the next telemetry call
        self.setpoints_accepted = 0
        self.setpoints_ignored = 0
        self.events: list[tuple[float, str]] = []
        self._now = 0.0
        self.p_true = self.p.copy()  # where the plant really is; self.p is the estimate
        self.nav_offset = np.zeros(3)  # p_true - p, carried into the plant's setpoints
        self.extnav_p: np.ndarray | None = None
        self.extnav_t: float | None = None
        self.ekf_failsafe = False
        #: the room's WSN measuring this vehicle: true NED position -> ranges (m,) [m]
        self.wsn = None

    def _read_boot_params(self) -> None:
        self.boot_params = {name: self.params[name] for name in BOOT_PARAMS}

    def reboot(self) -> None:
        """Read the boot-only parameters again (what a reboot does to them; nothing else of
        a reboot is modelled). Only on the ground, disarmed."""
        with self.lock:
            if self.armed:
                raise RuntimeError(f"vehicle {self.sysid} is armed: no reboot in flight")
            self._read_boot_params()

    # ------------------------------------------------------------------ state summaries
    @property
    def uses_extnav(self) -> bool:
        """Whether the horizontal position source is external navigation (``EK3_SRC1_POSXY``)."""
        return int(self.params["EK3_SRC1_POSXY"]) == SOURCE_EXTNAV

    @property
    def has_position(self) -> bool:
        """A position estimate: an EKF origin, and a fresh external fix when that is the
        source (as of the last call that told the time)."""
        if self.origin is None:
            return False
        if not self.uses_extnav:
            return True
        return self.extnav_t is not None and self._now - self.extnav_t <= EXTNAV_TIMEOUT

    @property
    def altitude(self) -> float:
        """Height above the ground [m]."""
        return self.ground_d - float(self.p[2])

    def _event(self, now: float, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append((now, text))
        self.pending.append(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    # ------------------------------------------------------------------ modes and arming
    def _set_mode(self, mode: int, now: float) -> int:
        if mode not in mav.COPTER_MODE_NAMES:
            return M.MAV_RESULT_FAILED  # no such mode: ArduCopter's set_mode fails
        if mode not in SUPPORTED_MODES:
            return M.MAV_RESULT_UNSUPPORTED  # an ArduCopter mode not modelled here
        if mode in NEEDS_POSITION and not self.has_position:
            self._event(now, "Mode change failed: requires position", M.MAV_SEVERITY_WARNING)
            return M.MAV_RESULT_FAILED
        self.mode = mode
        self._enter_mode(now)
        return M.MAV_RESULT_ACCEPTED

    def _enter_mode(self, now: float) -> None:
        self.cmd_p = self.p.copy() if self.airborne else self.cmd_p
        self.cmd_v = self.v.copy() if self.airborne else np.zeros(3)
        self.cmd_a = np.zeros(3)
        self.cmd_yaw = float(self.euler[2])
        self.cmd_yaw_rate = 0.0
        if self.mode == LAND:
            self.kind = "land"
        elif self.mode == RTL:
            self.kind, self.rtl_phase = "rtl", "climb"
        else:
            self.kind = "hold"
            self.goal = self.cmd_p.copy()

    def _arm(self, arm: bool, force: bool, now: float) -> int:
        if arm:
            if self.armed:
                return M.MAV_RESULT_ACCEPTED
            if not force:
                if self.mode not in ARMABLE_MODES:
                    self._event(now, "Arm: Mode not armable", M.MAV_SEVERITY_CRITICAL)
                    return M.MAV_RESULT_FAILED
                if self.mode in NEEDS_POSITION and not self.has_position:
                    self._event(now, "PreArm: Need Position Estimate", M.MAV_SEVERITY_CRITICAL)
                    return M.MAV_RESULT_FAILED
            self.armed = True
            self.airborne = False
            self.ekf_failsafe = False
            self.home = self.p.copy()
            self.cmd_p = self.p.copy()
            self.goal = self.p.copy()
            self.kind = "hold"
            self.ground_since = now
            self.pending.append(self._home_position())
            self._event(now, "Arming motors")
            return M.MAV_RESULT_ACCEPTED
        if not self.armed:
            return M.MAV_RESULT_ACCEPTED
        if self.airborne and not force:
            self._event(now, "Disarm: vehicle flying", M.MAV_SEVERITY_CRITICAL)
            return M.MAV_RESULT_FAILED
        self._disarm(now, "Disarming motors")
        return M.MAV_RESULT_ACCEPTED

    def _disarm(self, now: float, why: str) -> None:
        self.armed = False
        self.airborne = False
        self.kind = "hold"
        self.cmd_p = self.p.copy()
        self.cmd_p[2] = self.ground_d
        self.ground_since = None
        self._event(now, why)

    def _takeoff(self, alt: float, now: float) -> int:
        if self.mode != GUIDED or not self.armed or self.airborne or alt <= 0:
            return M.MAV_RESULT_FAILED
        self.airborne = True
        self.ground_since = None
        self.kind = "takeoff"
        self.cmd_p = self.p.copy()
        self.cmd_v = np.zeros(3)
        self.cmd_a = np.zeros(3)
        self.goal = np.array([self.p[0], self.p[1], self.home[2] - alt])
        self.last_target_t = now
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ message handling
    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.sysid):
            return False
        return target_component is None or target_component in (0, self.compid)

    def handle(self, msg, now: float) -> list:
        """Answer one incoming message; returns the replies to send (possibly none)."""
        with self.lock:
            self._now = now
            kind = msg.get_type()
            handler = getattr(self, "_on_" + kind.lower(), None)
            if handler is None:
                return []
            out = handler(msg, now) or []
            out.extend(self.pending)
            self.pending.clear()
            return out

    def _on_heartbeat(self, msg, now):
        if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
            self.last_gcs_heartbeat = now
            if self.gcs_failsafe:
                self.gcs_failsafe = False
                self._event(now, "GCS Failsafe Cleared")

    def _ack(self, msg, result):
        return [
            M.MAVLink_command_ack_message(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        ]

    def _on_command_long(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._ack(msg, self._command(msg.command, p, now))

    def _on_command_int(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7, msg.z)
        return self._ack(msg, self._command(msg.command, p, now))

    def _command(self, cmd: int, p: tuple, now: float) -> int:
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0] > 0.5, int(round(p[1])) == FORCE_MAGIC, now)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return M.MAV_RESULT_UNSUPPORTED
            return self._set_mode(int(p[1]), now)
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(float(p[6]), now)
        if cmd == M.MAV_CMD_NAV_LAND:
            return self._set_mode(LAND, now)
        if cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._set_mode(RTL, now)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), float(p[1]), now)
        if cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            hz = self.rates_hz.get(mid)
            self.pending.append(
                M.MAVLink_message_interval_message(mid, int(1e6 / hz) if hz else -1)
            )
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            m = self._message(int(p[0]), now)
            if m is None:
                return M.MAV_RESULT_UNSUPPORTED
            if m is False:
                return M.MAV_RESULT_FAILED
            self.pending.append(m)
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.pending.append(self._autopilot_version())
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] <= 0:
                return M.MAV_RESULT_FAILED
            self.params.set("WPNAV_SPEED", p[1] * 100.0)
            return M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_DO_SET_HOME:
            if p[0] > 0.5:
                self.home = self.p.copy()
            elif self.origin is not None:
                self.home = self._ned_of(p[4], p[5], p[6])
            else:
                return M.MAV_RESULT_FAILED
            self.pending.append(self._home_position())
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED

    def _set_interval(self, mid: int, interval_us: float, now: float) -> int:
        if self._message(mid, now) is None:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.rates_hz[mid] = 0.0
        elif interval_us == 0:
            self.rates_hz[mid] = DEFAULT_RATES.get(mid, 0.0)
        else:
            self.rates_hz[mid] = 1e6 / interval_us
        self.next_due.pop(mid, None)
        return M.MAV_RESULT_ACCEPTED

    def _on_request_data_stream(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        groups = (
            STREAMS.keys() if msg.req_stream_id == M.MAV_DATA_STREAM_ALL else [msg.req_stream_id]
        )
        for g in groups:
            for mid in STREAMS.get(g, []):
                self.rates_hz[mid] = rate
                self.next_due.pop(mid, None)
        return []

    def _on_set_mode(self, msg, now):
        if msg.target_system != self.sysid:
            return []
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._set_mode(int(msg.custom_mode), now)
        return []

    def _on_set_gps_global_origin(self, msg, now):
        if msg.target_system not in (0, self.sysid):
            return []
        if self.gps and int(self.params["EK3_SRC1_POSXY"]) != SOURCE_EXTNAV:
            return []  # EKF3 keeps the origin its GPS set, and says nothing
        self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        return [self._gps_origin()]

    def _on_set_position_target_local_ned(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        if self.mode != GUIDED or not self.armed or not self.airborne:
            self.setpoints_ignored += 1
            return []
        mask = msg.type_mask
        use_p = not (mask & mav.MASK_POS)
        use_v = not (mask & mav.MASK_VEL)
        use_a = not (mask & mav.MASK_ACC) and not (mask & mav.MASK_FORCE)
        if not (use_p or use_v or use_a):
            self.setpoints_ignored += 1
            return []
        frame = msg.coordinate_frame
        yaw = float(self.euler[2])
        pos = np.array([msg.x, msg.y, msg.z])
        vel = np.array([msg.vx, msg.vy, msg.vz])
        acc = np.array([msg.afx, msg.afy, msg.afz])
        if frame == M.MAV_FRAME_LOCAL_NED:
            pass
        elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED:
            pos = self.p + pos
        elif frame == M.MAV_FRAME_BODY_NED:
            vel, acc = _rot_yaw(yaw, vel), _rot_yaw(yaw, acc)
        elif frame == M.MAV_FRAME_BODY_OFFSET_NED:
            pos = self.p + _rot_yaw(yaw, pos)
            vel, acc = _rot_yaw(yaw, vel), _rot_yaw(yaw, acc)
        else:
            self.setpoints_ignored += 1
            return []
        self.setpoints_accepted += 1
        self.last_target_t = now
        self.guided_timed_out = False
        if not mask & mav.MASK_YAW:
            self.cmd_yaw = float(msg.yaw)
            self.cmd_yaw_rate = 0.0
        elif not mask & mav.MASK_YAW_RATE:
            self.cmd_yaw_rate = float(msg.yaw_rate)
        if use_p:
            self.goal = pos
            self.goal_t = now
            self.goal_v = vel if use_v else np.zeros(3)
            self.goal_a = acc if use_a else np.zeros(3)
            self.kind = "pos" if not (use_v or use_a) else "posvel"
        else:
            self.cmd_p = self.p.copy() if self.kind not in ("vel", "acc") else self.cmd_p
            self.cmd_v = vel if use_v else (self.cmd_v if self.kind in ("vel", "acc") else self.v)
            self.cmd_a = acc if use_a else np.zeros(3)
            self.kind = "vel" if not use_a else "acc"
        return []

    def _extnav_fix(self, ned, now) -> list:
        if int(self.boot_params["VISO_TYPE"]) == 0:
            return []  # no visual-odometry backend (chosen at boot): ArduPilot drops it
        self.extnav_p = np.asarray(ned, dtype=float)
        self.extnav_t = now
        return []

    def _on_vision_position_estimate(self, msg, now):
        return self._extnav_fix((msg.x, msg.y, msg.z), now)

    def _on_odometry(self, msg, now):
        if msg.frame_id not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            return []
        return self._extnav_fix((msg.x, msg.y, msg.z), now)

    # parameters -------------------------------------------------------------------------
    def _param_value(self, name: str):
        value = self.params[name]
        return M.MAVLink_param_value_message(
            name.encode(),
            value,
            self.params.type_of(name),
            len(self.params.names()),
            self.params.index(name),
        )

    def _on_param_request_list(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        return [self._param_value(n) for n in self.params.names()]

    def _on_param_request_read(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        names = self.params.names()
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                return []
            return [self._param_value(names[msg.param_index])]
        if msg.param_id in self.params.values:
            return [self._param_value(msg.param_id)]
        return []

    def _on_param_set(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        if not self.params.set(msg.param_id, float(msg.param_value)):
            return []
        return [self._param_value(msg.param_id)]

    # ------------------------------------------------------------------ telemetry
    def _time_boot_ms(self, now: float) -> int:
        return int(now * 1000) & 0xFFFFFFFF

    def _geodetic(self, ned) -> tuple[int, int, int]:
        lat0, lon0, alt0 = self.origin
        lat = lat0 + math.degrees(ned[0] / EARTH_RADIUS)
        lon = lon0 + math.degrees(ned[1] / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((alt0 - ned[2]) * 1e3))

    def _ned_of(self, lat, lon, alt) -> np.ndarray:
        lat0, lon0, alt0 = self.origin
        n = math.radians(lat - lat0) * EARTH_RADIUS
        e = math.radians(lon - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
        return np.array([n, e, alt0 - alt])

    def heartbeat(self):
        """The HEARTBEAT this vehicle sends: quadrotor, ArduPilot, its mode, armed, state."""
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == GUIDED:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        if self.gcs_failsafe:
            status = M.MAV_STATE_CRITICAL
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode, status, 3
        )

    def _sys_status(self):
        S = M
        present = (
            S.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | S.MAV_SYS_STATUS_SENSOR_3D_MAG
            | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | S.MAV_SYS_STATUS_AHRS
            | S.MAV_SYS_STATUS_SENSOR_BATTERY
            | S.MAV_SYS_STATUS_PREARM_CHECK
        )
        health = present if self.has_position else present & ~S.MAV_SYS_STATUS_PREARM_CHECK
        return M.MAVLink_sys_status_message(
            present, present, health, 100, 12600, 500, 100, 0, 0, 0, 0, 0, 0
        )

    def _extended_sys_state(self):
        if not self.airborne:
            landed = M.MAV_LANDED_STATE_ON_GROUND
        elif self.kind == "takeoff":
            landed = M.MAV_LANDED_STATE_TAKEOFF
        elif self.kind == "land" or (self.kind == "rtl" and self.rtl_phase == "land"):
            landed = M.MAV_LANDED_STATE_LANDING
        else:
            landed = M.MAV_LANDED_STATE_IN_AIR
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def _home_position(self):
        lat, lon, alt = self._geodetic(self.home) if self.origin else (0, 0, 0)
        return M.MAVLink_home_position_message(
            lat, lon, alt, *self.home, [1.0, 0, 0, 0], 0.0, 0.0, 0.0
        )

    def _gps_origin(self):
        lat0, lon0, alt0 = self.origin
        return M.MAVLink_gps_global_origin_message(
            int(round(lat0 * 1e7)), int(round(lon0 * 1e7)), int(round(alt0 * 1e3))
        )

    def _gps_raw(self, now: float):
        """GPS_RAW_INT: a 3D fix where the origin stands for GPS, NO_GPS indoors."""
        if self.gps and self.origin is not None:
            lat, lon, alt = self._geodetic(self.p)
            speed = int(round(float(np.hypot(self.v[0], self.v[1])) * 100))
            return M.MAVLink_gps_raw_int_message(
                int(now * 1e6), M.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 80, 120, speed, 65535, 12
            )
        return M.MAVLink_gps_raw_int_message(
            int(now * 1e6), M.GPS_FIX_TYPE_NO_GPS, 0, 0, 0, 65535, 65535, 65535, 65535, 0
        )

    def _autopilot_version(self):
        caps = (
            M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        )
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official
        return M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.sysid
        )

    def _message(self, mid: int, now: float):
        """Build message ``mid`` now, or None if this vehicle does not send it."""
        t = self._time_boot_ms(now)
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            return self._sys_status()
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self._extended_sys_state()
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            return M.MAVLink_attitude_message(t, *map(float, self.euler), *map(float, self.rates))
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version()
        if mid == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            return self._gps_raw(now)
        if mid == M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY:
            return None if self.wsn is None else ranges_message(now, self.wsn(self.p_true))
        if mid in (
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            M.MAVLINK_MSG_ID_HOME_POSITION,
            M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN,
        ):
            if not self.has_position:
                return False  # known, but not available without a position estimate
            if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
                return M.MAVLink_local_position_ned_message(
                    t, *map(float, self.p), *map(float, self.v)
                )
            if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
                return self._home_position()
            if mid == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
                return self._gps_origin()
            lat, lon, alt = self._geodetic(self.p)
            hdg = int(round(math.degrees(self.euler[2]) * 100)) % 36000
            vx, vy, vz = (int(round(c * 100)) for c in self.v)
            rel = int(round((self.home[2] - self.p[2]) * 1000))
            return M.MAVLink_global_position_int_message(t, lat, lon, alt, rel, vx, vy, vz, hdg)
        return None

    def telemetry(self, now: float) -> list:
        """Messages due at ``now`` (rates per SET_MESSAGE_INTERVAL), plus queued replies."""
        with self.lock:
            self._now = now
            out = list(self.pending)
            self.pending.clear()
            for mid, hz in self.rates_hz.items():
                if hz <= 0:
                    continue
                due = self.next_due.get(mid, now)
                if now + 1e-9 >= due:
                    m = self._message(mid, now)
                    if m is not None and m is not False:
                        out.append(m)
                    period = 1.0 / hz
                    self.next_due[mid] = max(due + period, now - period)
            return out

    # ------------------------------------------------------------------ the control loop
    def observe(self, now: float, p_ned, v_ned, euler_ned, rates) -> None:
        """Take the plant's latest state (NED) and run failsafes, timeouts and touchdown."""
        with self.lock:
            self._now = now
            self.p_true = np.asarray(p_ned, dtype=float)
            self.v = np.asarray(v_ned, dtype=float)
            if self.uses_extnav and self.extnav_t is not None:
                # the last external fix, carried forward with the velocity (the EKF's IMU)
                self.p = self.extnav_p + self.v * (now - self.extnav_t)
                if int(self.params["EK3_SRC1_POSZ"]) != SOURCE_EXTNAV:
                    self.p[2] = self.p_true[2]  # the barometer's height
            else:
                self.p = self.p_true
            self.nav_offset = self.p_true - self.p
            self.euler = np.asarray(euler_ned, dtype=float)
            self.rates = np.asarray(rates, dtype=float)
            self._failsafe_gcs(now)
            self._failsafe_ekf(now)
            if not self.armed:
                return
            landing = self.airborne and self.kind in ("land", "rtl")
            if landing and self._touched_down():
                # ArduCopter's land detector: the ground felt for LAND_DETECT_TIME, then
                # land complete (LAND and RTL disarm at once)
                if self.touch_since is None:
                    self.touch_since = now
                if now - self.touch_since >= LAND_DETECT_TIME:
                    self.airborne = False
                    self.ground_since = now
                    self.touch_since = None
                    self._disarm(now, "Land complete, disarming")
                    return
            else:
                self.touch_since = None
            if not self.airborne:
                delay = self.params["DISARM_DELAY"]
                if delay > 0 and self.ground_since is not None and now - self.ground_since > delay:
                    self._disarm(now, "Auto disarm: on ground")

    def _touched_down(self) -> bool:
        # the land detector feels the ground (thrust, accelerations), not the estimate
        height = self.ground_d - float(self.p_true[2])
        return height <= LANDED_ALT and abs(float(self.v[2])) < LANDED_VZ

    def _failsafe_ekf(self, now: float) -> None:
        """No position estimate for EKF_FAILSAFE_TIME in flight: land (FS_EKF_ACTION 1)."""
        if not self.uses_extnav or not (self.armed and self.airborne) or self.ekf_failsafe:
            return
        last = self.extnav_t if self.extnav_t is not None else -np.inf
        if now - last <= EKF_FAILSAFE_TIME:
            return
        self.ekf_failsafe = True
        self._event(now, "EKF Failsafe: lost position", M.MAV_SEVERITY_CRITICAL)
        if self.mode != LAND:
            self.mode = LAND
            self._enter_mode(now)

    def fault_failsafe(self, now: float, why: str) -> None:
        """The vehicle's software failed (``why``: its link's thread, the simulation's
        physics): land now if flying (LAND, whatever FS_GCS_ENABLE says: nothing will command
        it again), disarm if armed on the ground; one CRITICAL STATUSTEXT either way."""
        with self.lock:
            self._event(now, f"Internal Error Failsafe: {why}"[:50], M.MAV_SEVERITY_CRITICAL)
            if not self.armed:
                return
            if not self.airborne:
                self._disarm(now, "Internal Error: disarming on ground")
                return
            if self.mode != LAND:
                self.mode = LAND
                self._enter_mode(now)

    def motors_off(self, now: float, why: str) -> None:
        """Disarm at once, in flight too (the simulation cannot fly the vehicle any more)."""
        with self.lock:
            if self.armed:
                self._disarm(now, f"Internal Error: {why}"[:50])

    def _failsafe_gcs(self, now: float) -> None:
        enable = int(self.params["FS_GCS_ENABLE"])
        if self.last_gcs_heartbeat is None or self.gcs_failsafe or not self.armed:
            return
        if now - self.last_gcs_heartbeat <= self.params["FS_GCS_TIMEOUT"]:
            return
        if enable == 0:
            return
        self.gcs_failsafe = True
        if not self.airborne:
            self._disarm(now, "GCS Failsafe: disarming on ground")
            return
        self._event(now, "GCS Failsafe", M.MAV_SEVERITY_CRITICAL)
        if enable in (4, 5, 7) or not self.has_position:
            self.mode = LAND
        else:
            self.mode = RTL
        self._enter_mode(now)

    def setpoint(self, now: float, dt: float):
        """Advance the commanded state by ``dt`` [s] and return it.

        Returns
        -------
        rest : bool
            True when the vehicle sits on the ground (disarmed or not taken off).
        p, v, a : (3,) ndarray, NED [m, m/s, m/s^2]
        yaw : float, NED [rad]
        """
        with self.lock:
            self._now = now
            if not self.armed or not self.airborne:
                return True, self.p_true.copy(), np.zeros(3), np.zeros(3), float(self.euler[2])
            P = self.params
            limits = (
                P["WPNAV_SPEED"] / 100.0,
                P["WPNAV_ACCEL"] / 100.0,
                P["WPNAV_SPEED_UP"] / 100.0,
                P["WPNAV_SPEED_DN"] / 100.0,
                P["WPNAV_ACCEL_Z"] / 100.0,
            )
            kind = self.kind
            if kind in ("vel", "acc"):
                if now - self.last_target_t > self.params["GUID_TIMEOUT"]:
                    if not self.guided_timed_out:
                        self.guided_timed_out = True
                    self.cmd_v = np.zeros(3)
                    self.cmd_a = np.zeros(3)
                if kind == "acc":
                    self.cmd_v = self.cmd_v + self.cmd_a * dt
                self.cmd_p = self.cmd_p + self.cmd_v * dt
                out_v, out_a = self.cmd_v.copy(), self.cmd_a.copy()
            elif kind == "posvel":
                # ArduCopter's pos-vel-accel target times out too (GUIDED_POSVEL_TIMEOUT_MS,
                # GUID_TIMEOUT): the target stops where it had got to, nothing flies on
                age = min(now - self.goal_t, self.params["GUID_TIMEOUT"])
                self.cmd_p = self.goal + self.goal_v * age + 0.5 * self.goal_a * age**2
                out_v, out_a = self.goal_v + self.goal_a * age, self.goal_a.copy()
                if now - self.goal_t > self.params["GUID_TIMEOUT"]:
                    out_v, out_a = np.zeros(3), np.zeros(3)
            else:
                if kind == "land" or (kind == "rtl" and self.rtl_phase == "land"):
                    speed = (
                        self.params["LAND_SPEED"]
                        if self.altitude < 10.0
                        else self.params["WPNAV_SPEED_DN"]
                    ) / 100.0
                    # descend at the landing speed, horizontal target held; the target keeps
                    # sinking below ground until touchdown is detected
                    goal = np.array([self.cmd_p[0], self.cmd_p[1], self.ground_d + 1.0])
                    land_limits = limits[:3] + (speed,) + limits[4:]
                    self._shape(goal, land_limits, dt)
                elif kind == "rtl":
                    self._rtl_step(limits, dt, now)
                else:  # hold, pos, takeoff
                    self._shape(self.goal, limits, dt)
                    if kind == "takeoff" and np.allclose(self.cmd_p, self.goal):
                        self.kind = "pos"
                out_v, out_a = self.cmd_v.copy(), self.cmd_a.copy()
            if self.cmd_yaw_rate:
                self.cmd_yaw = float(
                    (self.cmd_yaw + self.cmd_yaw_rate * dt + np.pi) % (2 * np.pi) - np.pi
                )
            # the plant flies in truth what the autopilot commands in its estimated frame
            return False, self.cmd_p + self.nav_offset, out_v, out_a, self.cmd_yaw

    def _shape(self, goal: np.ndarray, limits: tuple, dt: float) -> None:
        self.cmd_p, self.cmd_v, self.cmd_a = shape_towards(self.cmd_p, self.cmd_v, goal, limits, dt)

    def _rtl_step(self, limits: tuple, dt: float, now: float) -> None:
        """RTL: climb to RTL_ALT (if lower), fly home, loiter RTL_LOIT_TIME, then land."""
        rtl_d = self.home[2] - self.params["RTL_ALT"] / 100.0
        if self.rtl_phase == "climb":
            goal = np.array([self.cmd_p[0], self.cmd_p[1], min(rtl_d, self.cmd_p[2])])
        else:
            goal = np.array([self.home[0], self.home[1], self.cmd_p[2]])
        self._shape(goal, limits, dt)
        arrived = np.allclose(self.cmd_p, goal) and np.linalg.norm(self.p - goal) < 0.2
        if self.rtl_phase == "climb" and arrived:
            self.rtl_phase = "return"
        elif self.rtl_phase == "return" and arrived:
            self.rtl_phase, self.rtl_loiter_until = (
                "loiter",
                now + self.params["RTL_LOIT_TIME"] / 1000.0,
            )
        elif self.rtl_phase == "loiter" and now >= self.rtl_loiter_until:
            self.rtl_phase = "land"
