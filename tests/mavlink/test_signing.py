"""MAVLink 2 signing: a third party on the vehicle's port, sending unsigned, wrongly signed,
replayed and forged commands and setpoints, moves no vehicle; the station's signed ones work."""

from __future__ import annotations

import logging
import struct

import numpy as np
import pytest

from flocking.mavlink import signing
from flocking.mavlink.signing import SecretKey
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import M, free_udp_port

KEY = SecretKey.from_passphrase("fleet secret for the tests")
OTHER = SecretKey.from_passphrase("someone else's secret")


def send_raw(conn, msg, codec=None) -> bytes:
    """Pack ``msg`` with ``codec`` (``conn``'s own by default), write it, return the bytes."""
    codec = codec or conn.mav
    buf = msg.pack(codec)
    codec.seq = (codec.seq + 1) % 256
    conn.write(buf)
    return buf


def target_msg(sysid, ned):
    return M.MAVLink_set_position_target_local_ned_message(
        0, sysid, 1, M.MAV_FRAME_LOCAL_NED, 3576, *ned, 0, 0, 0, 0, 0, 0, 0, 0
    )


def command_msg(sysid, cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    return M.MAVLink_command_long_message(sysid, 1, cmd, 0, *p)


def attempts(sysid):
    """What an intruder tries: disarm (forced), LAND, and a setpoint far away."""
    return [
        command_msg(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196),
        command_msg(sysid, M.MAV_CMD_DO_SET_MODE, 1, 9),
        target_msg(sysid, (8.0, 8.0, -4.0)),
    ]


def settled(fleet, room_p, tol=0.05):
    s = fleet.snapshot()
    return np.linalg.norm(s.q[0] - room_p) < tol and np.linalg.norm(s.v[0]) < 0.05


@pytest.fixture
def signed_flight(fleets, station_factory):
    """One vehicle serving udpin; the station signs up the vehicle and takes off to 2 m."""
    port = free_udp_port()
    fleet = fleets(f"udpin:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st = station_factory(f"udpout:127.0.0.1:{port}")
    st.wait_vehicles([1])
    assert not fleet.vehicles[0].signed
    stamp = signing.timestamp_now()
    send_raw(st.conns[0], signing.setup_signing_message(1, KEY, stamp))
    signing.enable(st.conns[0], KEY, initial_timestamp=stamp + 1)
    st.pump(2, lambda: fleet.vehicles[0].signed, "vehicle signing on")
    st.set_origin(1)
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 2.0) == M.MAV_RESULT_ACCEPTED
    st.pump(15, lambda: settled(fleet, [0, 0, 2.0]), "signed takeoff")
    intruder = station_factory(f"udpout:127.0.0.1:{port}", sysid=250)
    return fleet, st, intruder


def assert_untouched(fleet, st, intruder, room_p):
    intruder.pump(0.2)
    st.pump(0.6)  # six simulated seconds
    assert st.mode(1) == "GUIDED" and st.armed(1)
    assert settled(fleet, room_p)


def test_unsigned_commands_and_setpoints_are_ignored(signed_flight):
    fleet, st, intruder = signed_flight
    rejected0 = fleet.vehicles[0].rejected
    for msg in attempts(1) * 3:
        send_raw(intruder.conns[0], msg)
    assert_untouched(fleet, st, intruder, [0, 0, 2.0])
    assert fleet.vehicles[0].rejected >= rejected0 + 9
    # the intruder's unsigned SETUP_SIGNING cannot switch signing off either
    send_raw(intruder.conns[0], signing.disable_signing_message(1))
    for msg in attempts(1):
        send_raw(intruder.conns[0], msg)
    assert_untouched(fleet, st, intruder, [0, 0, 2.0])
    assert fleet.vehicles[0].signed


def test_wrongly_signed_commands_are_ignored(signed_flight):
    fleet, st, intruder = signed_flight
    signing.enable(intruder.conns[0], OTHER)
    for msg in attempts(1) * 3:
        send_raw(intruder.conns[0], msg)
    assert_untouched(fleet, st, intruder, [0, 0, 2.0])


def test_replayed_signed_packets_are_ignored(signed_flight):
    fleet, st, intruder = signed_flight
    go_a = send_raw(st.conns[0], target_msg(1, (1.0, 0.0, -2.0)))  # room (0, 1, 2)
    st.pump(10, lambda: settled(fleet, [0, 1.0, 2.0]), "signed target A")
    st.position_target(1, (0.0, 1.0, -2.0))  # room (1, 0, 2)
    st.pump(10, lambda: settled(fleet, [1.0, 0, 2.0]), "signed target B")
    land = send_raw(st.conns[0], command_msg(1, M.MAV_CMD_DO_SET_MODE, 1, 9))
    st.pump(1, lambda: st.mode(1) == "LAND", "signed LAND")
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    st.position_target(1, (0.0, 1.0, -2.0))
    st.pump(10, lambda: settled(fleet, [1.0, 0, 2.0]), "back at B")
    for raw in (go_a, land, go_a):
        intruder.conns[0].write(raw)  # byte-exact copies of the station's signed packets
    assert_untouched(fleet, st, intruder, [1.0, 0, 2.0])


def test_forged_future_timestamp_does_not_lock_the_station_out(signed_flight):
    """A packet claiming the station's stream with a far-future timestamp and a bad signature
    must not advance the stream's timestamp (pymavlink's own check would)."""
    fleet, st, intruder = signed_flight
    real = target_msg(1, (0.0, 3.0, -2.0))
    buf = bytearray(real.pack(st.conns[0].mav))
    future = signing.timestamp_now() + 10**12
    buf[-12:-6] = struct.pack("<IH", future & 0xFFFFFFFF, future >> 32)
    buf[-6:] = b"\x00" * 6
    intruder.conns[0].write(bytes(buf))
    intruder.pump(0.2)
    st.position_target(1, (0.0, 1.0, -2.0))  # the station's next, correctly signed target
    st.pump(10, lambda: settled(fleet, [1.0, 0, 2.0]), "station still obeyed")


def test_key_is_not_in_logs_or_reprs(fleets, station_factory, caplog):
    caplog.set_level(logging.DEBUG)
    port = free_udp_port()
    fleet = fleets(f"udpin:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st = station_factory(f"udpout:127.0.0.1:{port}")
    st.wait_vehicles([1])
    send_raw(st.conns[0], signing.setup_signing_message(1, KEY))
    st.pump(2, lambda: fleet.vehicles[0].signed, "signing on")
    text = caplog.text + repr(KEY) + str(KEY) + repr(fleet.vehicles[0].__dict__)
    assert KEY.value.hex() not in text
    assert "signing enabled" in caplog.text
    assert "redacted" in repr(KEY)


def test_key_change_refused_while_armed(fleets, station_factory):
    port = free_udp_port()
    fleet = fleets(f"udpin:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    st = station_factory(f"udpout:127.0.0.1:{port}")
    st.wait_vehicles([1])
    st.set_origin(1)
    assert st.set_mode(1, "GUIDED") == 0
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    send_raw(st.conns[0], signing.setup_signing_message(1, KEY))
    st.pump(0.5)
    assert not fleet.vehicles[0].signed
    assert fleet.vehicles[0].rejected_signing_setups == 1


def test_keys_from_files(tmp_path):
    (tmp_path / "hex").write_text(KEY.value.hex() + "\n")
    (tmp_path / "phrase").write_text("fleet secret for the tests\n")
    assert SecretKey.from_file(tmp_path / "hex") == KEY
    assert SecretKey.from_file(tmp_path / "phrase") == KEY
    with pytest.raises(ValueError):
        SecretKey(b"short")
