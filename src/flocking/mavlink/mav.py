"""The one place pymavlink is imported: MAVLink 2 selected before the first import.

pymavlink reads ``MAVLINK20`` when :mod:`pymavlink.mavutil` is first imported; without it
MAVLink 1 is loaded and extension fields raise ``TypeError``. Importing this module sets it
and checks that the loaded dialect really is MAVLink 2.
"""

from __future__ import annotations

import os
import socket
import threading

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
if mavlink.WIRE_PROTOCOL_VERSION != "2.0":
    raise ImportError(
        "pymavlink was imported with MAVLink 1 before flocking.gcs; set MAVLINK20=1 "
        "in the environment (or import flocking.mavlink.mav first)"
    )

_CONNECTING = threading.Lock()  # connect() changes the default socket timeout meanwhile

#: ArduCopter custom mode number -> name (pymavlink's table) and its inverse.
COPTER_MODE_NAMES: dict[int, str] = dict(mavutil.mode_mapping_acm)
COPTER_MODES: dict[str, int] = {name: num for num, name in COPTER_MODE_NAMES.items()}

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that skips ArduPilot's arming/disarming checks.
FORCE_MAGIC = 21196

#: SET_POSITION_TARGET_LOCAL_NED type_mask values (bit set = field ignored).
TYPE_MASK_POSITION = 0b0000_1101_1111_1000  # 3576: x, y, z (+ yaw)
TYPE_MASK_VELOCITY = 0b0000_1101_1100_0111  # 3527: vx, vy, vz (+ yaw)
TYPE_MASK_POS_VEL = 0b0000_1101_1100_0000  # 3520: position and velocity (+ yaw)
MASK_POS = 0b111
MASK_VEL = 0b111 << 3
MASK_ACC = 0b111 << 6
MASK_FORCE = 1 << 9
MASK_YAW = 1 << 10
MASK_YAW_RATE = 1 << 11


def connect(url: str, source_system: int, source_component: int, baud: int = 57600):
    """Open a pymavlink connection spelled as pymavlink spells it.

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` or a
        serial device path (``baud`` applies).
    source_system, source_component : int
        This end's MAVLink system and component ids.

    Returns
    -------
    pymavlink ``mavfile``; robust parsing on, so bad bytes become ``BAD_DATA`` messages
    instead of exceptions.

    Raises
    ------
    UsageError
        A malformed URL (:func:`flocking.mavlink.urls.parse_url`).
    Unavailable
        Opening it failed: an unknown host, a port in use, a connection refused, no answer
        within :data:`flocking.mavlink.urls.CONNECT_TIMEOUT` (one try, no retries), a serial
        device that cannot be opened.
    """
    from flocking.mavlink import urls

    parsed = urls.parse_url(url, url)
    if parsed is not None and not parsed.listens:
        urls.resolve(parsed)
    tcp = url.startswith("tcp:")
    try:
        with _CONNECTING:  # the default timeout applies to the socket pymavlink makes now
            old = socket.getdefaulttimeout()
            socket.setdefaulttimeout(urls.CONNECT_TIMEOUT if tcp else old)
            try:
                conn = mavutil.mavlink_connection(
                    url,
                    baud=baud,
                    source_system=source_system,
                    source_component=source_component,
                    robust_parsing=True,
                    autoreconnect=tcp,
                    retries=0,  # one try at first: a refusal is reported at once
                )
            finally:
                socket.setdefaulttimeout(old)
    except (OSError, ValueError) as exc:
        raise urls.open_failure(url, exc) from None
    if tcp:
        conn.retries = 3  # reconnecting after a drop: pymavlink's default attempts
    conn.mav.robust_parsing = True
    return conn


def new_codec(source_system: int = 255, source_component: int = 0):
    """A MAVLink 2 packer with no file behind it (for sizes, redaction and tests)."""

    class _Sink:
        def write(self, buf):
            return len(buf)

    return mavlink.MAVLink(_Sink(), srcSystem=source_system, srcComponent=source_component)
