"""MAVLink commands to one simulated vehicle (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): COMMAND_LONG and COMMAND_INT addressed to
it, each answered with a COMMAND_ACK whose result is ArduCopter's; the command's work is done by
the part whose job it is (modes and arming, message rates, parameters, home).
"""

from __future__ import annotations

from flocking.mavlink.mav import FORCE_MAGIC
from flocking.mavlink.mav import mavlink as M
from flocking.sitl.flight_modes import LAND, RTL


class Commands:
    """COMMAND_LONG / COMMAND_INT: addressing, the command table, the COMMAND_ACK."""

    def _for_me(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.sysid):
            return False
        return target_component is None or target_component in (0, self.compid)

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
            return self._get_interval(int(p[0]))
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(int(p[0]), now)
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
                self.home = self.q.copy()
            elif self.origin is not None:
                self.home = self._ned_of(p[4], p[5], p[6])
            else:
                return M.MAV_RESULT_FAILED
            self.pending.append(self._home_position())
            return M.MAV_RESULT_ACCEPTED
        return M.MAV_RESULT_UNSUPPORTED
