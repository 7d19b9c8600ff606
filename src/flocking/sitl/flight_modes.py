"""ArduCopter's flight modes, arming and takeoff for one simulated vehicle (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`).

- modes STABILIZE, LOITER (idle: hold), GUIDED, LAND, RTL, BRAKE; GUIDED, LOITER, RTL and
  BRAKE need a position estimate (:mod:`flocking.sitl.position_estimate`); a mode number
  ArduCopter does not have is refused with FAILED, one it has but not modelled here with
  UNSUPPORTED;
- arming only in GUIDED, LOITER or STABILIZE (unless forced with 21196), disarming in flight
  only when forced; MAV_CMD_NAV_TAKEOFF only in GUIDED and armed on the ground.
"""

from __future__ import annotations

import numpy as np

from flocking.mavlink import mav
from flocking.mavlink.mav import COPTER_MODES
from flocking.mavlink.mav import mavlink as M

STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE = (
    COPTER_MODES[k] for k in ("STABILIZE", "GUIDED", "LOITER", "RTL", "LAND", "BRAKE")
)
SUPPORTED_MODES = {STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE}
NEEDS_POSITION = {GUIDED, LOITER, RTL, BRAKE}
ARMABLE_MODES = {STABILIZE, GUIDED, LOITER}


class FlightModes:
    """The vehicle's mode, armed and airborne state, and the changes of them that MAVLink asks
    for (DO_SET_MODE, SET_MODE, ARM_DISARM, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH)."""

    def _init_flight_modes(self) -> None:
        self.mode = STABILIZE
        self.armed = False
        self.airborne = False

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
        self.cmd_q = self.q.copy() if self.airborne else self.cmd_q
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
            self.goal = self.cmd_q.copy()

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
            self.home = self.q.copy()
            self.cmd_q = self.q.copy()
            self.goal = self.q.copy()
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
        self.cmd_q = self.q.copy()
        self.cmd_q[2] = self.ground_d
        self.ground_since = None
        self._event(now, why)

    def _takeoff(self, alt: float, now: float) -> int:
        if self.mode != GUIDED or not self.armed or self.airborne or alt <= 0:
            return M.MAV_RESULT_FAILED
        self.airborne = True
        self.ground_since = None
        self.kind = "takeoff"
        self.cmd_q = self.q.copy()
        self.cmd_v = np.zeros(3)
        self.cmd_a = np.zeros(3)
        self.goal = np.array([self.q[0], self.q[1], self.home[2] - alt])
        self.last_target_t = now
        return M.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, msg, now):
        if msg.target_system != self.sysid:
            return []
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._set_mode(int(msg.custom_mode), now)
        return []
