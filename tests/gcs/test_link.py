"""The station's link against simulated vehicles: routing by system id, commands with ACKs and
retries (also through a lossy, slow relay), the .tlog read back by pymavlink, the budget.

StationLinks, vehicles and relays share the test's lockstep clock (conftest ``clock``): every time
and timeout here is mission time [s], and no result depends on the machine's load."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.gcs.budget import DOWNLINK_DEFAULT, packed_size, radio_budget
from flocking.gcs.link import Link, StationLinks
from flocking.gcs.vehicle_handle import CommandRefused, CommandTimeout
from flocking.mavlink.signing import SecretKey
from flocking.mavlink.tlog import TlogWriter
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import ORIGIN, SCALE, LossyRelay, M, free_udp_port, mavutil

CLOCK_SCALE = SCALE  # the lockstep clock's nominal scale (for PlainStation's wall timeouts)


@pytest.fixture
def link(clock):
    """``Link(url, ...)`` on the test's clock, its heartbeat at 1 Hz (mission time)."""

    def make(url, **kwargs):
        kwargs.setdefault("heartbeat_period", 1.0)
        return Link(url, clock=clock, **kwargs)

    return make


@pytest.fixture
def stations(clock):
    made = []

    def make(links):
        s = StationLinks(links, clock).start()
        made.append(s)
        return s

    yield make
    for s in made:
        s.stop()
    for s in made:
        for link in s.links:
            assert not link.endpoint.alive and link.endpoint.error is None


def at(h, ned, tol=0.05):
    m = h.latest.get("LOCAL_POSITION_NED")
    return m is not None and np.linalg.norm([m.x - ned[0], m.y - ned[1], m.z - ned[2]]) < tol


def fly_and_land(handles, alt=2.0):
    for h in handles.values():
        h.set_origin(*ORIGIN)
        h.set_mode("GUIDED")
        h.arm()
        h.takeoff(alt)
    for h in handles.values():
        assert h.wait(lambda h: "LOCAL_POSITION_NED" in h.latest, 5)
        home = h.latest["LOCAL_POSITION_NED"]
        assert h.wait(lambda h, home=home: at(h, (home.x, home.y, -alt)), 15)
    for s, h in handles.items():
        h.set_position_target((float(s), -float(s), -alt - 0.5))
    for s, h in handles.items():
        assert h.wait(lambda h, s=s: at(h, (float(s), -float(s), -alt - 0.5)), 15)
    for h in handles.values():
        h.land()
    for h in handles.values():
        assert h.wait(lambda h: not h.armed, 20)


@pytest.mark.parametrize("topology", ["shared port", "port each"])
def test_six_vehicles_through_the_link(fleets, stations, link, tmp_path, topology):
    n = 6
    tlog = TlogWriter(tmp_path / "flight.tlog")
    if topology == "shared port":
        port = free_udp_port()
        links = [link(f"udpin:127.0.0.1:{port}", tlog=tlog)]
        fleets(f"udpout:127.0.0.1:{port}", count=n)
    else:
        ports = [free_udp_port() for _ in range(n)]
        links = [link(f"udpin:127.0.0.1:{p}", tlog=tlog) for p in ports]
        fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=n)
    station = stations(links)
    handles = station.wait_for(range(1, n + 1), 10)
    assert station.duplicates() == []
    assert handles[1].param("FS_GCS_ENABLE") == 0
    fly_and_land(handles)
    station.stop()
    tlog.close()
    # read back with pymavlink: the same messages, same count, same order
    back = mavutil.mavlink_connection(str(tmp_path / "flight.tlog"))
    read = []
    while (m := back.recv_match()) is not None:
        read.append(m)
    back.close()
    assert len(read) == tlog.count
    assert len(read) > 1000
    types = {m.get_type() for m in read}
    assert {
        "HEARTBEAT",
        "COMMAND_LONG",
        "COMMAND_ACK",
        "SET_POSITION_TARGET_LOCAL_NED",
        "LOCAL_POSITION_NED",
    } <= types
    stamps = [m._timestamp for m in read]
    assert stamps == sorted(stamps)


def test_tlog_count_and_order_match_what_went_over_the_link(fleets, stations, link, tmp_path):
    port = free_udp_port()
    path = tmp_path / "one.tlog"
    tlog = TlogWriter(path)
    record = []
    the_link = link(f"udpin:127.0.0.1:{port}", tlog=tlog)
    inner = tlog.write

    def write(msg):  # what the link hands the writer, in order
        record.append((msg.get_type(), msg.get_srcSystem(), msg.get_seq()))
        inner(msg)

    tlog.write = write
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, origin=ORIGIN)
    station = stations([the_link])
    h = station.wait_for([1], 10)[1]
    h.set_mode("GUIDED")
    h.param("GUID_TIMEOUT")
    station.stop()
    tlog.close()
    back = mavutil.mavlink_connection(str(path))
    read = []
    while (m := back.recv_match()) is not None:
        read.append((m.get_type(), m.get_srcSystem(), m.get_seq()))
    assert read == record
    assert ("COMMAND_LONG", 255, read[[r[0] for r in read].index("COMMAND_LONG")][2]) in read


def test_commands_through_a_lossy_slow_relay(fleets, stations, link, clock):
    """20% of packets dropped each way, 200 ms delay (mission time): retries every 1 s get
    every command through (a longer timeout would give DISARM_DELAY time to disarm a vehicle
    waiting for its takeoff, as ArduCopter would). The handles' timeouts are wall seconds,
    ``SCALE`` mission seconds each on this clock: ``timeout=1.0`` gave 10 s, one lost ARM
    acknowledgement then let DISARM_DELAY (10 s) disarm the vehicle before its takeoff, and
    the test failed whenever the drops fell on one (about 1 run in 8 beside two busy loops)."""
    station_port = free_udp_port()
    relay = LossyRelay(station_port, drop=0.2, delay=0.2, seed=1, clock=clock)
    try:
        fleets(f"udpout:127.0.0.1:{relay.port}", count=2, origin=ORIGIN)
        station = stations([link(f"udpin:127.0.0.1:{station_port}")])
        handles = station.wait_for([1, 2], 10)
        results = []
        retry = 1.0 / SCALE  # [s] wall: 1 s of mission time per attempt
        for h in handles.values():
            results.append(h.set_mode("GUIDED", timeout=retry, retries=8))
            results.append(h.arm(timeout=retry, retries=8))
            results.append(h.takeoff(1.5, timeout=retry, retries=8))
        assert all(r.accepted for r in results)
        for h in handles.values():
            assert h.wait(lambda h: "LOCAL_POSITION_NED" in h.latest, 5)
            home = h.latest["LOCAL_POSITION_NED"]
            assert h.wait(lambda h, home=home: at(h, (home.x, home.y, -1.5)), 15)
        for h in handles.values():
            h.land(timeout=retry, retries=8)
        for h in handles.values():
            assert h.wait(lambda h: not h.armed, 20)
        assert relay.dropped > 0
    finally:
        relay.close()


def test_refusals_and_timeouts_are_reported(fleets, stations, link):
    port = free_udp_port()
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1)
    the_link = link(f"udpin:127.0.0.1:{port}")
    station = stations([the_link])
    h = station.wait_for([1], 10)[1]
    with pytest.raises(CommandRefused):
        h.set_mode("GUIDED")  # no EKF origin yet
    res = h.set_mode("GUIDED", check=False)
    assert res.result == M.MAV_RESULT_FAILED and res.attempts == 1
    # a vehicle that never answers: every retry times out
    from flocking.gcs.vehicle_handle import VehicleHandle

    ghost = VehicleHandle(the_link, 42)
    with pytest.raises(CommandTimeout):
        ghost.arm(timeout=0.1, retries=2)


def test_signed_link_flies_and_keeps_the_key_out_of_the_tlog(fleets, stations, link, tmp_path):
    key = SecretKey.from_passphrase("link test key")
    port = free_udp_port()
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=2)
    tlog = TlogWriter(tmp_path / "signed.tlog")
    the_link = link(f"udpin:127.0.0.1:{port}", tlog=tlog)
    station = stations([the_link])
    handles = station.wait_for([1, 2], 10)
    for h in handles.values():
        h.setup_signing(key)
    assert handles[1].wait(lambda h: all(v.signed for v in fleet.vehicles), 5)
    the_link.enable_signing(key)
    handles[1].latest.clear()
    assert handles[1].wait(lambda h: "HEARTBEAT" in h.latest, 5)  # signed traffic accepted
    fly_and_land(handles, alt=1.0)
    station.stop()
    tlog.close()
    data = (tmp_path / "signed.tlog").read_bytes()
    assert key.value not in data
    back = mavutil.mavlink_connection(str(tmp_path / "signed.tlog"))
    setups = []
    while (m := back.recv_match()) is not None:
        if m.get_type() == "SETUP_SIGNING":
            setups.append(m)
    assert len(setups) == 2 and all(not any(m.secret_key) for m in setups)


def test_radio_budget_from_packed_sizes():
    assert packed_size("HEARTBEAT") == 21
    assert packed_size("SET_POSITION_TARGET_LOCAL_NED") == 65
    assert packed_size("SET_POSITION_TARGET_LOCAL_NED", signed=True) == 78
    b = radio_budget(
        6, uplink={"SET_POSITION_TARGET_LOCAL_NED": 10.0}, downlink={}, station_heartbeat=1.0
    )
    assert b.uplink == 6 * 10 * 65 + 21
    assert b.downlink == 0
    full = radio_budget(6)
    assert full.total == pytest.approx(sum(full.per_message.values()))
    assert full.fits(2 * full.total) and not full.fits(2 * full.total - 1)  # 50% headroom
    assert not full.fits(57600 / 8)  # six vehicles at these rates overload a 57.6 kbit/s radio
    assert radio_budget(6, signed=True).total > full.total
    assert radio_budget(6, shared=False).total < full.total / 5


def test_a_refused_retry_counts_when_the_first_attempt_worked(fleets, stations, link):
    """Lose every ACK of the first takeoff: the retry is refused (already flying, as on
    ArduCopter), and the handle reports success because the vehicle is seen in the air."""
    port = free_udp_port()
    fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, origin=ORIGIN)
    the_link = link(f"udpin:127.0.0.1:{port}")
    station = stations([the_link])
    h = station.wait_for([1], 10)[1]
    h.set_mode("GUIDED")
    h.arm()
    deliver = h.deliver
    dropped = []

    def lose_first_takeoff_ack(msg):
        if msg.get_type() == "COMMAND_ACK" and msg.command == M.MAV_CMD_NAV_TAKEOFF and not dropped:
            dropped.append(msg)
            return
        deliver(msg)

    h.deliver = lose_first_takeoff_ack
    res = h.takeoff(1.0, timeout=0.3)
    assert dropped and dropped[0].result == M.MAV_RESULT_ACCEPTED
    assert res.attempts == 2 and res.result == M.MAV_RESULT_FAILED
    assert res.effect_seen and res.accepted
    with pytest.raises(CommandRefused):  # without a known effect, a refusal is a refusal
        h.takeoff(1.0, timeout=0.3, effect=None)
    h.land()


def test_budget_bounds_the_bytes_on_the_wire(fleets, station_factory):
    """Six vehicles at their default rates: per simulated second the station receives each
    message type at the budget's rate, and no more bytes than the budget (which packs every
    message at full length; MAVLink 2 trims trailing zeros, so the wire carries less)."""
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=6, origin=ORIGIN)
    st.wait_vehicles(range(1, 7))
    st.pump(0.5)
    conn = st.conns[0]
    rx0, tx0, t0, n0 = (
        conn.mav.total_bytes_received,
        conn.mav.total_bytes_sent,
        fleet.now(),
        len(st.history),
    )
    st.pump(1.2)  # twelve simulated seconds
    rx, tx, t = conn.mav.total_bytes_received, conn.mav.total_bytes_sent, fleet.now()
    budget = radio_budget(6, uplink={}, station_heartbeat=1.0)
    counts = {}
    for m in st.history[n0:]:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for name, hz in DOWNLINK_DEFAULT.items():
        assert counts[name] / (t - t0) == pytest.approx(6 * hz, rel=0.1), name
    assert 0.6 * budget.downlink < (rx - rx0) / (t - t0) <= budget.downlink
    # the station heartbeats once per simulated second: one more than the window holds whole
    assert (tx - tx0) / (t - t0) <= budget.uplink * 13 / 12


def test_a_killed_station_lands_every_vehicle(fleets, stations, link, clock):
    """FS_GCS_ENABLE=5 on three vehicles; the station's link stops: all land and disarm."""
    port = free_udp_port()
    fleet = fleets(
        f"udpout:127.0.0.1:{port}",
        plant=PointMassPlant(),
        count=3,
        origin=ORIGIN,
        params={"FS_GCS_ENABLE": 5},
    )
    the_link = link(f"udpin:127.0.0.1:{port}")
    station = stations([the_link])
    handles = station.wait_for([1, 2, 3], 10)
    for h in handles.values():
        assert h.param("FS_GCS_ENABLE") == 5
        h.set_mode("GUIDED")
        h.arm()
        h.takeoff(1.5)
    for h in handles.values():
        assert h.wait(lambda h: h.in_air and h.mode == "GUIDED", 5)
    # ArduCopter arms its GCS failsafe only once it has heard SYSID_MYGCS
    heard = clock.wait_for(
        lambda: all(ap.last_gcs_heartbeat is not None for ap in fleet.autopilots),
        clock.now() + 5,
    )
    assert heard, "the station's heartbeat never reached the vehicles"
    t0 = fleet.now()
    the_link.stop()  # the station dies: no more heartbeats
    landed = clock.wait_for(lambda: not fleet.snapshot().armed.any(), clock.now() + 40)
    assert landed, "vehicles still armed"
    snap = fleet.snapshot()
    assert snap.mode == ("LAND",) * 3 and (snap.q[:, 2] == 0).all()
    for ap in fleet.autopilots:  # FS_GCS_TIMEOUT after the last heartbeat it heard
        when = [t for t, text in ap.events if text == "GCS Failsafe"]
        assert len(when) == 1
        assert 5.0 < when[0] - ap.last_gcs_heartbeat <= 5.0 + 2 * fleet.dt
        assert t0 - 1.5 < ap.last_gcs_heartbeat <= t0 + 0.5


def test_a_silent_link_is_seen_and_picked_up_again(fleets, stations, link, clock):
    """A relay that drops everything for a while: the handle's silence grows past 3 s
    (simulated), then traffic resumes on the same handle."""
    station_port = free_udp_port()
    relay = LossyRelay(station_port, drop=0.0, delay=0.0, clock=clock)
    try:
        fleets(f"udpout:127.0.0.1:{relay.port}", plant=PointMassPlant(), count=1)
        station = stations([link(f"udpin:127.0.0.1:{station_port}")])
        h = station.wait_for([1], 10)[1]
        relay.drop = 1.0
        clock.sleep_until(clock.now() + 3.2)
        assert h.silence > 3.0
        relay.drop = 0.0
        n0 = h.received
        assert h.wait(lambda h: h.received > n0 + 5, 5)
        assert h.silence < 0.2
        assert station.vehicles()[1] is h
    finally:
        relay.close()
