"""MAVLink 2 signing on real ArduCopter firmware: the station keys the vehicles with
SETUP_SIGNING and flies the mission signed; then, on a vehicle's other link (SERIAL1),
ArduPilot itself rejects an unsigned PARAM_SET, one signed with another key, and a replay of
a signed one it accepted, while a freshly signed one is taken (the control)."""

from __future__ import annotations

import time

import pytest
from missions import fleet_mission

from flocking.gcs.station import fly_mission
from flocking.mavlink.mav import connect, mavlink
from flocking.mavlink.signing import SecretKey, timestamp_now

pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
PARAM = "FS_GCS_TIMEOUT"  # a float parameter the mission does not touch (5 s by default)
ANSWER = 2.0  # [s] wall to wait for an echo
AHEAD = 3600.0  # [s] the probe's signing stamps ahead of the wall clock (see Probe.sign_with)


class Probe:
    """A client on an instance's SERIAL1 (TCP 5762 + 10 I) as system 250."""

    def __init__(self, inst, key: SecretKey):
        self.inst, self.key = inst, key
        self.conn = connect(f"tcp:127.0.0.1:{5762 + 10 * inst.instance}", 250, 190)

    def sign_with(self, key: SecretKey | None) -> None:
        """Sign with ``key`` (None: unsigned). ArduPilot takes a new signed stream only if its
        timestamp is at most a minute behind its own, which follows its GPS time (SITL's runs
        at the speed-up, ahead of this machine's clock, and its time cannot be asked for
        unsigned): the probe's stamps run :data:`AHEAD` of this machine's."""
        if key is None:
            self.conn.disable_signing()
        else:
            start = timestamp_now(time.time() + AHEAD)
            self.conn.setup_signing(
                key.value, sign_outgoing=True, initial_timestamp=start, link_id=1
            )

    def set_message(self, value: float):
        return mavlink.MAVLink_param_set_message(
            self.inst.sysid, 1, PARAM.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
        )

    def send_bytes(self, buf: bytes) -> None:
        self.conn.write(buf)

    def packed(self, msg) -> bytes:
        return bytes(msg.pack(self.conn.mav))

    def echo(self, since: float) -> float | None:
        """The first PARAM_VALUE of PARAM heard within ANSWER s (after draining)."""
        end = since + ANSWER
        while time.monotonic() < end:
            m = self.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
            if m is not None and m.param_id == PARAM and m.get_srcSystem() == self.inst.sysid:
                return float(m.param_value)
        return None

    def read(self) -> float:
        """PARAM read with the right key."""
        self.sign_with(self.key)
        for _ in range(5):
            self.conn.mav.param_request_read_send(self.inst.sysid, 1, PARAM.encode(), -1)
            v = self.echo(time.monotonic())
            if v is not None:
                return v
        raise AssertionError(f"no {PARAM} from vehicle {self.inst.sysid}")

    def try_set(self, value: float, key: SecretKey | None) -> float | None:
        self.sign_with(key)
        self.drain()
        t = time.monotonic()
        self.send_bytes(self.packed(self.set_message(value)))
        return self.echo(t)

    def drain(self) -> None:
        while self.conn.recv_match(blocking=False) is not None:
            pass

    def close(self) -> None:
        self.conn.close()


def test_signed_mission_then_arducopter_rejects_unsigned_wrong_key_and_replay(
    three_arducopters, tmp_path
):
    fleet = three_arducopters
    (tmp_path / "fleet.key").write_text("correct horse battery staple\n")
    mission = fleet_mission(
        fleet, "six-arducopter", folder=tmp_path, signing_key_file="fleet.key", hold=1.0
    )
    key = SecretKey.from_file(tmp_path / "fleet.key")
    run = fly_mission(mission, tmp_path / "flight")
    assert run.station["lost"] == [] and run.result.log.t_reached is not None
    assert "fleet.key" not in {p.name for p in (tmp_path / "flight").iterdir()}

    probe = Probe(fleet.instances[0], key)
    try:
        before = probe.read()
        # unsigned, and signed with another key: no echo, the value unchanged
        assert probe.try_set(before + 1.0, None) is None
        assert probe.try_set(before + 2.0, SecretKey.from_passphrase("not the key")) is None
        assert probe.read() == before
        # signed with the fleet key: taken (the control), and the packet kept
        probe.sign_with(key)
        probe.drain()
        accepted = probe.packed(probe.set_message(before + 3.0))
        t = time.monotonic()
        probe.send_bytes(accepted)
        assert probe.echo(t) == before + 3.0
        assert probe.try_set(before, key) == before  # back, with a newer timestamp
        # the kept packet again: a replay, rejected
        probe.drain()
        t = time.monotonic()
        probe.send_bytes(accepted)
        assert probe.echo(t) is None
        assert probe.read() == before
    finally:
        probe.close()
        unsign(fleet, key)


def unsign(fleet, key: SecretKey) -> None:
    """Signing off on every instance (SETUP_SIGNING with a zero key, signed), for the fixture's
    next user; checked by an unsigned parameter read being answered."""
    from flocking.mavlink.signing import disable_signing_message

    for inst in fleet.instances:
        probe = Probe(inst, key)
        try:
            probe.sign_with(key)
            probe.send_bytes(probe.packed(disable_signing_message(inst.sysid)))
            time.sleep(0.5)
            probe.sign_with(None)
            for _ in range(5):
                probe.conn.mav.param_request_read_send(inst.sysid, 1, PARAM.encode(), -1)
                if probe.echo(time.monotonic()) is not None:
                    break
            else:
                raise AssertionError(f"vehicle {inst.sysid} still signing")
        finally:
            probe.close()
