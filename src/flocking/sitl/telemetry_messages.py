"""The messages one simulated vehicle sends about itself (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): HEARTBEAT, SYS_STATUS,
EXTENDED_SYS_STATE, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, GPS_RAW_INT,
HOME_POSITION, GPS_GLOBAL_ORIGIN, AUTOPILOT_VERSION, built from its state now; with a WSN tag
(:attr:`TelemetryMessages.wsn`), the ranges the room's reference nodes measure to the vehicle,
as DEBUG_FLOAT_ARRAY (:mod:`flocking.mavlink.wsn_ranges`). When they are sent is
:mod:`flocking.sitl.message_rates`' job.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.mavlink.mav import mavlink as M
from flocking.mavlink.wsn_ranges import ranges_message
from flocking.sitl.flight_modes import GUIDED


class TelemetryMessages:
    """Builds each telemetry message from the vehicle's state (:meth:`_message` by id)."""

    def _init_telemetry_messages(self) -> None:
        #: the room's WSN measuring this vehicle: true NED position -> ranges (m,) [m]
        self.wsn = None

    def _time_boot_ms(self, now: float) -> int:
        return int(now * 1000) & 0xFFFFFFFF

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
            lat, lon, alt = self._geodetic(self.q)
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
            return None if self.wsn is None else ranges_message(now, self.wsn(self.q_true))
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
                    t, *map(float, self.q), *map(float, self.v)
                )
            if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
                return self._home_position()
            if mid == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
                return self._gps_origin()
            lat, lon, alt = self._geodetic(self.q)
            hdg = int(round(math.degrees(self.euler[2]) * 100)) % 36000
            vx, vy, vz = (int(round(c * 100)) for c in self.v)
            rel = int(round((self.home[2] - self.q[2]) * 1000))
            return M.MAVLink_global_position_int_message(t, lat, lon, alt, rel, vx, vy, vz, hdg)
        return None
