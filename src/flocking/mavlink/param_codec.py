"""How an integer parameter travels in the float ``param_value`` of PARAM_VALUE and PARAM_SET.

The MAVLink parameter protocol allows two encodings, and the vehicle decides which:

- C cast (ArduPilot): ``param_value = (float) value``; 5 travels as 5.0.
- byte-wise (PX4, MAVSDK's ParamServer): the integer's bytes fill the float's, little-endian,
  zero-padded; 5 (INT32) travels as the float whose bits are 0x00000005 (7.0e-45).

A vehicle says which in AUTOPILOT_VERSION (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST or
_BYTEWISE). Without either flag, ArduPilot casts and every other autopilot is taken to be
byte-wise, as MAVSDK's and QGroundControl's clients do. REAL32 values are the same either way.

Limits: C-cast integers above 2**24 lose precision in the float (ArduPilot's own limit).
Byte-wise 32-bit integers whose bytes form a signalling NaN (0x7F800001-0x7FBFFFFF and
0xFF800001-0xFFBFFFFF; INT32 -8388607 to -4194305, for instance) cannot pass through a Python
float, which pymavlink's param_value is: they come back with the NaN quieted (bit 22 set).
"""

from __future__ import annotations

import struct

from flocking.mavlink.mav import mavlink

M = mavlink
C_CAST = "c_cast"
BYTEWISE = "bytewise"

#: MAV_PARAM_TYPE -> struct format of the integer in the float's first bytes
_INT_FORMATS = {
    M.MAV_PARAM_TYPE_UINT8: "<B",
    M.MAV_PARAM_TYPE_INT8: "<b",
    M.MAV_PARAM_TYPE_UINT16: "<H",
    M.MAV_PARAM_TYPE_INT16: "<h",
    M.MAV_PARAM_TYPE_UINT32: "<I",
    M.MAV_PARAM_TYPE_INT32: "<i",
}


def encoding_of(heartbeat, autopilot_version=None) -> str:
    """The parameter encoding of a vehicle from its HEARTBEAT and AUTOPILOT_VERSION (either
    may be None: then ArduPilot's C cast, the autopilot this station flies)."""
    caps = getattr(autopilot_version, "capabilities", 0)
    if caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST:
        return C_CAST
    if caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE:
        return BYTEWISE
    if heartbeat is None or heartbeat.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return C_CAST
    return BYTEWISE


def is_integer(param_type: int) -> bool:
    """Whether ``param_type`` (a ``MAV_PARAM_TYPE``) is one of the integer types."""
    return param_type in _INT_FORMATS


def decode(param_value: float, param_type: int, encoding: str) -> float:
    """The parameter's value from PARAM_VALUE's ``param_value`` and ``param_type``."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None or encoding == C_CAST:
        return float(param_value)
    raw = struct.pack("<f", param_value)
    return float(struct.unpack(fmt, raw[: struct.calcsize(fmt)])[0])


def encode(value: float, param_type: int, encoding: str) -> float:
    """PARAM_SET's ``param_value`` for ``value`` of type ``param_type`` (integers rounded)."""
    fmt = _INT_FORMATS.get(param_type)
    if fmt is None:
        return float(value)
    if encoding == C_CAST:
        return float(round(value))
    raw = struct.pack(fmt, int(round(value))).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def stored(value: float, param_type: int) -> float:
    """``value`` as the vehicle keeps it: integers rounded, REAL32 rounded to float32."""
    if is_integer(param_type):
        return float(round(value))
    return struct.unpack("<f", struct.pack("<f", value))[0]
