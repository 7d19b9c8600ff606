"""The commanded state one simulated vehicle hands its plant each period (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): how each kind of target moves it (hold,
position, position-velocity, velocity, acceleration, takeoff, land, RTL), under ArduCopter's
WPNAV speed and acceleration limits (:mod:`flocking.sitl.target_shaping`).

- velocity and acceleration targets stop after GUID_TIMEOUT (a position target with them stops
  where it had got to), position targets do not;
- LAND descends at LAND_SPEED below 10 m (WPNAV_SPEED_DN above); RTL climbs to RTL_ALT (if
  lower), flies home, loiters RTL_LOIT_TIME, then lands.
"""

from __future__ import annotations

import numpy as np

from flocking.sitl.target_shaping import shape_towards


class CommandedState:
    """The commanded position, velocity, acceleration and yaw (NED), the ``kind`` of target
    they follow (hold | pos | posvel | vel | acc | takeoff | land | rtl) and its goal."""

    def _init_commanded_state(self, yaw_ned: float) -> None:
        # the commanded state handed to the plant (NED) and the target it moves to
        self.cmd_q = self.home.copy()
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

    def setpoint(self, now: float, dt: float):
        """Advance the commanded state by ``dt`` [s] and return it.

        Returns
        -------
        rest : bool
            True when the vehicle sits on the ground (disarmed or not taken off).
        q, v, a : (3,) ndarray, NED [m, m/s, m/s^2]
            Position, velocity and acceleration.
        yaw : float, NED [rad]
        """
        with self.lock:
            self._now = now
            if not self.armed or not self.airborne:
                return True, self.q_true.copy(), np.zeros(3), np.zeros(3), float(self.euler[2])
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
                self.cmd_q = self.cmd_q + self.cmd_v * dt
                out_v, out_a = self.cmd_v.copy(), self.cmd_a.copy()
            elif kind == "posvel":
                # ArduCopter's pos-vel-accel target times out too (GUIDED_POSVEL_TIMEOUT_MS,
                # GUID_TIMEOUT): the target stops where it had got to, nothing flies on
                age = min(now - self.goal_t, self.params["GUID_TIMEOUT"])
                self.cmd_q = self.goal + self.goal_v * age + 0.5 * self.goal_a * age**2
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
                    goal = np.array([self.cmd_q[0], self.cmd_q[1], self.ground_d + 1.0])
                    land_limits = limits[:3] + (speed,) + limits[4:]
                    self._shape(goal, land_limits, dt)
                elif kind == "rtl":
                    self._rtl_step(limits, dt, now)
                else:  # hold, pos, takeoff
                    self._shape(self.goal, limits, dt)
                    if kind == "takeoff" and np.allclose(self.cmd_q, self.goal):
                        self.kind = "pos"
                out_v, out_a = self.cmd_v.copy(), self.cmd_a.copy()
            if self.cmd_yaw_rate:
                self.cmd_yaw = float(
                    (self.cmd_yaw + self.cmd_yaw_rate * dt + np.pi) % (2 * np.pi) - np.pi
                )
            # the plant flies in truth what the autopilot commands in its estimated frame
            return False, self.cmd_q + self.nav_offset, out_v, out_a, self.cmd_yaw

    def _shape(self, goal: np.ndarray, limits: tuple, dt: float) -> None:
        self.cmd_q, self.cmd_v, self.cmd_a = shape_towards(self.cmd_q, self.cmd_v, goal, limits, dt)

    def _rtl_step(self, limits: tuple, dt: float, now: float) -> None:
        """RTL: climb to RTL_ALT (if lower), fly home, loiter RTL_LOIT_TIME, then land."""
        rtl_d = self.home[2] - self.params["RTL_ALT"] / 100.0
        if self.rtl_phase == "climb":
            goal = np.array([self.cmd_q[0], self.cmd_q[1], min(rtl_d, self.cmd_q[2])])
        else:
            goal = np.array([self.home[0], self.home[1], self.cmd_q[2]])
        self._shape(goal, limits, dt)
        arrived = np.allclose(self.cmd_q, goal) and np.linalg.norm(self.q - goal) < 0.2
        if self.rtl_phase == "climb" and arrived:
            self.rtl_phase = "return"
        elif self.rtl_phase == "return" and arrived:
            self.rtl_phase, self.rtl_loiter_until = (
                "loiter",
                now + self.params["RTL_LOIT_TIME"] / 1000.0,
            )
        elif self.rtl_phase == "loiter" and now >= self.rtl_loiter_until:
            self.rtl_phase = "land"
