"""GUIDED-mode targets sent to one simulated vehicle (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): SET_POSITION_TARGET_LOCAL_NED only for this
system (or broadcast), only in GUIDED and airborne (a target during the takeoff replaces the
takeoff, as in ArduCopter), honouring type_mask and the local, offset and body frames. How the
commanded state then follows the target (and when velocity and acceleration targets time out)
is :mod:`flocking.sitl.commanded_state`'s job.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.mavlink import mav
from flocking.mavlink.mav import mavlink as M
from flocking.sitl.flight_modes import GUIDED


def _rot_yaw(yaw: float, v: np.ndarray) -> np.ndarray:
    """Rotate a body-frame (forward, right, down) vector by heading ``yaw`` into NED."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


class GuidedTargets:
    """SET_POSITION_TARGET_LOCAL_NED: accepted (``setpoints_accepted``) or ignored
    (``setpoints_ignored``), and the target it sets."""

    def _init_guided_targets(self) -> None:
        self.last_target_t = 0.0
        self.guided_timed_out = False
        self.setpoints_accepted = 0
        self.setpoints_ignored = 0

    def _on_set_position_target_local_ned(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        if self.mode != GUIDED or not self.armed or not self.airborne:
            self.setpoints_ignored += 1
            return []
        mask = msg.type_mask
        use_q = not (mask & mav.MASK_POS)
        use_v = not (mask & mav.MASK_VEL)
        use_a = not (mask & mav.MASK_ACC) and not (mask & mav.MASK_FORCE)
        if not (use_q or use_v or use_a):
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
            pos = self.q + pos
        elif frame == M.MAV_FRAME_BODY_NED:
            vel, acc = _rot_yaw(yaw, vel), _rot_yaw(yaw, acc)
        elif frame == M.MAV_FRAME_BODY_OFFSET_NED:
            pos = self.q + _rot_yaw(yaw, pos)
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
        if use_q:
            self.goal = pos
            self.goal_t = now
            self.goal_v = vel if use_v else np.zeros(3)
            self.goal_a = acc if use_a else np.zeros(3)
            self.kind = "pos" if not (use_v or use_a) else "posvel"
        else:
            self.cmd_q = self.q.copy() if self.kind not in ("vel", "acc") else self.cmd_q
            self.cmd_v = vel if use_v else (self.cmd_v if self.kind in ("vel", "acc") else self.v)
            self.cmd_a = acc if use_a else np.zeros(3)
            self.kind = "vel" if not use_a else "acc"
        return []
