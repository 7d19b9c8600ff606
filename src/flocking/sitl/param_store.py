"""ArduCopter parameters a simulated vehicle keeps (names, defaults and MAVLink types as in
ArduCopter 4.x; speeds in cm/s as ArduCopter stores them)."""

from __future__ import annotations

from dataclasses import dataclass

from flocking.mavlink.mav import mavlink

INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT32 = mavlink.MAV_PARAM_TYPE_INT32
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32

#: name -> (default, MAV_PARAM_TYPE), both as ArduCopter 4.6 reports them (checked against
#: ArduCopter SITL by tests/ardupilot/test_vehicle_behaviour.py)
DEFAULTS: dict[str, tuple[float, int]] = {
    "SYSID_THISMAV": (1, INT16),
    "SYSID_MYGCS": (255, INT16),
    "FS_GCS_ENABLE": (0, INT8),  # 0 off (ArduCopter's default), 1 RTL, 5 land
    "FS_GCS_TIMEOUT": (5.0, REAL32),  # [s]
    "GUID_TIMEOUT": (3.0, REAL32),  # [s], velocity/acceleration targets only
    "WPNAV_SPEED": (1000.0, REAL32),  # [cm/s] horizontal
    "WPNAV_SPEED_UP": (250.0, REAL32),  # [cm/s]
    "WPNAV_SPEED_DN": (150.0, REAL32),  # [cm/s]
    "WPNAV_ACCEL": (250.0, REAL32),  # [cm/s^2] horizontal
    "WPNAV_ACCEL_Z": (100.0, REAL32),  # [cm/s^2] vertical
    "LAND_SPEED": (50, INT16),  # [cm/s] final descent
    "RTL_ALT": (1500, INT32),  # [cm]
    "RTL_LOIT_TIME": (5000, INT32),  # [ms] over home before the final descent
    "DISARM_DELAY": (10, INT8),  # [s] auto-disarm on the ground, 0 = never
    "PILOT_TKOFF_ALT": (0.0, REAL32),  # [cm]
    "ARMING_CHECK": (1, INT32),
    "EK3_SRC1_POSXY": (3, INT8),  # 3 GPS, 6 external navigation (VISION_POSITION_ESTIMATE)
    "EK3_SRC1_POSZ": (1, INT8),  # 1 baro, 6 external navigation
    "VISO_TYPE": (0, INT8),  # 0 none: VISION_POSITION_ESTIMATE/ODOMETRY dropped; 1 MAVLink
    "FS_EKF_ACTION": (1, INT8),  # 1 land
    "FRAME_CLASS": (1, INT8),  # quad
}


@dataclass
class ParamStore:
    """Parameter values by name, in ArduPilot's fixed order (index = position in DEFAULTS)."""

    values: dict[str, float]

    @classmethod
    def defaults(cls, **overrides: float) -> ParamStore:
        """ArduCopter's defaults of :data:`DEFAULTS`, with ``overrides`` by name.

        Raises
        ------
        KeyError
            An override of a parameter not in :data:`DEFAULTS`.
        """
        values = {name: float(d) for name, (d, _) in DEFAULTS.items()}
        for name, value in overrides.items():
            if name not in values:
                raise KeyError(f"unknown parameter {name}")
            values[name] = float(value)
        return cls(values)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def names(self) -> list[str]:
        """Parameter names in ArduPilot's order (PARAM_VALUE's ``param_index``)."""
        return list(self.values)

    def index(self, name: str) -> int:
        """The ``param_index`` of ``name``."""
        return self.names().index(name)

    def type_of(self, name: str) -> int:
        """The ``MAV_PARAM_TYPE`` of ``name``."""
        return DEFAULTS[name][1]

    def set(self, name: str, value: float) -> bool:
        """Set a known parameter (integers rounded as ArduPilot stores them); False if unknown."""
        if name not in self.values:
            return False
        if self.type_of(name) != REAL32:
            value = float(round(value))
        self.values[name] = float(value)
        return True
