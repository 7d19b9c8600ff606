"""The failsafes of one simulated vehicle, as ArduCopter 4.x has them (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`).

- the GCS failsafe: once a heartbeat from SYSID_MYGCS has been seen, FS_GCS_TIMEOUT without one
  while armed triggers FS_GCS_ENABLE's action (land for 4/5/7 or without a position
  estimate, RTL otherwise; disarm on the ground); FS_GCS_ENABLE 0 (ArduCopter's default)
  keeps flying; a heartbeat from it again clears the failsafe (the mode stays);
- the EKF failsafe: with external navigation as the position source, no fix in flight for
  EKF_FAILSAFE_TIME lands the vehicle (FS_EKF_ACTION 1, ArduCopter's default);
- not ArduCopter's: a fault of the simulation's own threads (the vehicle's link, the
  physics) lands it, or disarms it on the ground (:meth:`Failsafes.fault_failsafe`).
"""

from __future__ import annotations

import numpy as np

from flocking.mavlink.mav import mavlink as M
from flocking.sitl.flight_modes import LAND, RTL

EKF_FAILSAFE_TIME = 1.0  # [s] without a position estimate in flight: EKF failsafe


class Failsafes:
    """The GCS heartbeat it last heard, the GCS and EKF failsafes, and the simulation's own
    (a fault of its threads)."""

    def _init_failsafes(self) -> None:
        self.last_gcs_heartbeat: float | None = None
        self.gcs_failsafe = False
        self.ekf_failsafe = False

    def _on_heartbeat(self, msg, now):
        if msg.get_srcSystem() == int(self.params["SYSID_MYGCS"]):
            self.last_gcs_heartbeat = now
            if self.gcs_failsafe:
                self.gcs_failsafe = False
                self._event(now, "GCS Failsafe Cleared")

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
