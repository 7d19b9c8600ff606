"""The two encodings of integer parameters in MAVLink's float param_value (C cast, byte-wise),
and how the station tells which one a vehicle uses."""

from __future__ import annotations

import struct

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from flocking.mavlink import param_codec as pc
from mavtest import M

RANGES = {
    M.MAV_PARAM_TYPE_INT8: (-(2**7), 2**7 - 1),
    M.MAV_PARAM_TYPE_UINT8: (0, 2**8 - 1),
    M.MAV_PARAM_TYPE_INT16: (-(2**15), 2**15 - 1),
    M.MAV_PARAM_TYPE_UINT16: (0, 2**16 - 1),
    M.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
    M.MAV_PARAM_TYPE_UINT32: (0, 2**32 - 1),
}


def signalling_nan_bits(value: int, ptype: int) -> bool:
    """32-bit integers whose bytes are a signalling NaN: a Python float (and so pymavlink's
    param_value) cannot carry them, the NaN comes back quiet (bit 22 set)."""
    if ptype not in (M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_UINT32):
        return False
    bits = value & 0xFFFFFFFF
    return bits & 0x7F800000 == 0x7F800000 and bits & 0x003FFFFF != 0 and not bits & 0x00400000


def float32(x: float) -> float:
    """``x`` as it travels in param_value (pymavlink packs it as a 32-bit float)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


@given(data=st.data(), ptype=st.sampled_from(sorted(RANGES)))
def test_integers_round_trip_both_encodings(data, ptype):
    lo, hi = RANGES[ptype]
    value = data.draw(st.integers(lo, hi))
    assume(not signalling_nan_bits(value, ptype))
    for enc in (pc.C_CAST, pc.BYTEWISE):
        got = pc.decode(float32(pc.encode(value, ptype, enc)), ptype, enc)
        if enc == pc.C_CAST:
            assert got == float32(value)  # exact up to 2**24, then float32's rounding
        else:
            assert got == value  # exact: the integer's own bytes


@pytest.mark.parametrize("enc", [pc.C_CAST, pc.BYTEWISE])
def test_real32_is_the_same_either_way(enc):
    assert (
        pc.decode(pc.encode(2.5, M.MAV_PARAM_TYPE_REAL32, enc), M.MAV_PARAM_TYPE_REAL32, enc) == 2.5
    )


def test_the_encodings_are_the_protocols():
    assert pc.encode(5, M.MAV_PARAM_TYPE_INT32, pc.C_CAST) == 5.0
    bits = struct.pack("<f", pc.encode(5, M.MAV_PARAM_TYPE_INT32, pc.BYTEWISE))
    assert bits == b"\x05\x00\x00\x00"
    assert (
        pc.encode(-2, M.MAV_PARAM_TYPE_INT8, pc.BYTEWISE)
        == struct.unpack("<f", b"\xfe\x00\x00\x00")[0]
    )
    assert (
        pc.decode(struct.unpack("<f", b"\xff\x00\x00\x00")[0], M.MAV_PARAM_TYPE_UINT8, pc.BYTEWISE)
        == 255
    )


def test_which_encoding_a_vehicle_uses():
    def heartbeat(autopilot):
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 0, 3)

    def version(caps):
        return M.MAVLink_autopilot_version_message(
            caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0
        )

    assert pc.encoding_of(heartbeat(M.MAV_AUTOPILOT_ARDUPILOTMEGA)) == pc.C_CAST
    assert pc.encoding_of(None) == pc.C_CAST  # nothing heard yet: the autopilot we fly
    assert pc.encoding_of(heartbeat(M.MAV_AUTOPILOT_PX4)) == pc.BYTEWISE
    assert pc.encoding_of(heartbeat(M.MAV_AUTOPILOT_GENERIC)) == pc.BYTEWISE  # MAVSDK's
    cast = version(M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    bytewise = version(M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    assert pc.encoding_of(heartbeat(M.MAV_AUTOPILOT_PX4), cast) == pc.C_CAST
    assert pc.encoding_of(heartbeat(M.MAV_AUTOPILOT_ARDUPILOTMEGA), bytewise) == pc.BYTEWISE
