"""Where one simulated vehicle believes it is: its EKF, as far as a station can tell (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`).

- a position estimate needs an EKF origin, which indoors means SET_GPS_GLOBAL_ORIGIN (a
  vehicle with GPS keeps its own and ignores it, as EKF3 does);
- position source EK3_SRC1_POSXY: 3 (GPS, or here any configured/sent origin) or 6 (external
  navigation): then a position estimate also needs VISION_POSITION_ESTIMATE or ODOMETRY within
  EXTNAV_TIMEOUT; the vehicle reports and flies its estimate (the last fix, dead-reckoned with
  the true velocity as the EKF would with its IMU), so a biased fix moves the real vehicle
  (losing it in flight is :mod:`flocking.sitl.failsafes`' EKF failsafe);
  the fixes are used only with VISO_TYPE 1 (ArduPilot has no visual-odometry backend with
  VISO_TYPE 0, its default, and drops them); VISO_TYPE is read at boot only
  (:mod:`flocking.sitl.param_service`); the height is the fix's with EK3_SRC1_POSZ 6,
  else the barometer's (here: the true height);
- the geodetic positions it reports, from its origin (a spherical Earth).
"""

from __future__ import annotations

import math

import numpy as np

from flocking.mavlink.ardupilot import SOURCE_EXTNAV
from flocking.mavlink.mav import mavlink as M

EARTH_RADIUS = 6378137.0  # [m]
EXTNAV_TIMEOUT = 0.5  # [s] an external fix older than this is no position estimate


class PositionEstimate:
    """The EKF origin, the external fixes, and the estimate ``q`` made of them."""

    def _init_position_estimate(self, origin: tuple[float, float, float] | None) -> None:
        self.origin = origin
        self.gps = origin is not None  # a configured origin stands for a GPS with a 3D fix
        self.nav_offset = np.zeros(3)  # q_true - q, carried into the plant's setpoints
        self.extnav_q: np.ndarray | None = None
        self.extnav_t: float | None = None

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
        return self.ground_d - float(self.q[2])

    def _estimate_position(self, now: float) -> None:
        """The estimate ``q`` at ``now`` from the truth ``q_true`` and the external fixes."""
        if self.uses_extnav and self.extnav_t is not None:
            # the last external fix, carried forward with the velocity (the EKF's IMU)
            self.q = self.extnav_q + self.v * (now - self.extnav_t)
            if int(self.params["EK3_SRC1_POSZ"]) != SOURCE_EXTNAV:
                self.q[2] = self.q_true[2]  # the barometer's height
        else:
            self.q = self.q_true
        self.nav_offset = self.q_true - self.q

    def _on_set_gps_global_origin(self, msg, now):
        if msg.target_system not in (0, self.sysid):
            return []
        if self.gps and int(self.params["EK3_SRC1_POSXY"]) != SOURCE_EXTNAV:
            return []  # EKF3 keeps the origin its GPS set, and says nothing
        self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        return [self._gps_origin()]

    def _extnav_fix(self, ned, now) -> list:
        if int(self.boot_params["VISO_TYPE"]) == 0:
            return []  # no visual-odometry backend (chosen at boot): ArduPilot drops it
        self.extnav_q = np.asarray(ned, dtype=float)
        self.extnav_t = now
        return []

    def _on_vision_position_estimate(self, msg, now):
        return self._extnav_fix((msg.x, msg.y, msg.z), now)

    def _on_odometry(self, msg, now):
        if msg.frame_id not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_FRD):
            return []
        return self._extnav_fix((msg.x, msg.y, msg.z), now)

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
