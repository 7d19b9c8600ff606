"""Touchdown and the automatic disarms of one simulated vehicle (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): LAND (and RTL's final descent) disarms once
its land detector has felt the ground for 1 s (LAND_DETECT_TIME); a vehicle armed on the ground
disarms after DISARM_DELAY.
"""

from __future__ import annotations

LANDED_ALT = 0.05  # [m] above ground: touchdown
LANDED_VZ = 0.25  # [m/s]
LAND_DETECT_TIME = 1.0  # [s] ArduCopter's LAND_DETECTOR_TRIGGER_SEC: on the ground this long


class LandDetector:
    """Land complete, and the disarm of a vehicle left armed on the ground."""

    def _init_land_detector(self) -> None:
        self.ground_since: float | None = None
        self.touch_since: float | None = None  # [s] the land detector has felt the ground

    def _detect_landing(self, now: float) -> None:
        """Disarm a landing vehicle that has touched down, or an idle one on the ground."""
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
        height = self.ground_d - float(self.q_true[2])
        return height <= LANDED_ALT and abs(float(self.v[2])) < LANDED_VZ
