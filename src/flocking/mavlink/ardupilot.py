"""ArduCopter facts that both sides of the link rely on: the station (preflight, radio budget)
and the simulated vehicles (``flocking.sitl``) read them from here, so neither imports the other.
"""

from __future__ import annotations

from flocking.mavlink.mav import mavlink as M

SOURCE_EXTNAV = 6  # EK3_SRC1_POSXY value for external navigation
#: parameters read at boot only (ArduPilot's ``@RebootRequired: True``)
BOOT_PARAMS = ("VISO_TYPE",)

#: default message rates [Hz] (ArduPilot's SRn_ defaults are of this order)
DEFAULT_RATES = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 4.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 4.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 4.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
}
#: REQUEST_DATA_STREAM groups -> messages (ArduPilot's stream grouping)
STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: [
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
    ],
    M.MAV_DATA_STREAM_POSITION: [
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    ],
    M.MAV_DATA_STREAM_EXTRA1: [M.MAVLINK_MSG_ID_ATTITUDE],
}

__all__ = ["BOOT_PARAMS", "DEFAULT_RATES", "SOURCE_EXTNAV", "STREAMS"]
