"""The ground station when links fail: a vehicle killed mid-flight, a link that comes back, a
killed or interrupted station, a lossy slow relay, and signing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from stationtest import (
    Background,
    make_mission,
    mission_dict,
    wait_all_disarmed,
    wait_flying,
    wait_transit,
)

from flocking.base.clock import LockstepClock
from flocking.gcs.station import fly_mission
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import LossyRelay, free_udp_port

matplotlib.use("Agg")

CLOCK_SCALE = 5.0  # the missions' station.time_scale: wall-second timeouts alike
N = 6
SCALE = 5.0
SRC = str(Path(__file__).resolve().parents[2] / "src")


def _shared(fleets, n=N, scale=SCALE, **kw):
    port = free_udp_port()
    fleet = fleets(
        f"udpout:127.0.0.1:{port}", count=n, plant=PointMassPlant(), time_scale=scale, **kw
    )
    return fleet, [f"udpin:127.0.0.1:{port}"] * n


def _land_events(run):
    return {e["sysid"]: e["t"] for e in run.station["events"] if e["what"].endswith("-> LAND")}


def _failsafes(fleet):
    return [any(text == "GCS Failsafe" for _, text in ap.events) for ap in fleet.autopilots]


@pytest.mark.parametrize("policy", ["hold", "land"])
def test_a_killed_vehicle_is_lost_within_the_timeout_and_the_others_follow_the_policy(
    clock, fleets, tmp_path, policy
):
    fleet, urls = _shared(fleets)
    mission = make_mission(urls, max_speed=0.5, on_loss=policy, loss_hold=2.0)
    bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
    wait_flying(fleet)
    wait_transit(fleet)  # (about 15 s)
    fleet.vehicles[2].endpoint.stop()  # vehicle 3's radio dies
    run = bg.result()
    assert run.station["lost"] == [3]
    lost = [e for e in run.station["events"] if e["what"] == "lost"]
    assert [e["sysid"] for e in lost] == [3]
    # declared lost after lost_timeout (3 s) of silence, within one telemetry period + a poll
    assert 3.0 < lost[0]["silence"] < 3.0 + 0.5
    t_lost = lost[0]["t"]
    landed = _land_events(run)
    others = [s for s in range(1, N + 1) if s != 3]
    assert set(others) <= set(landed)
    if policy == "hold":  # the others held loss_hold before the station landed them
        assert all(landed[s] >= t_lost + 2.0 for s in others)
    else:
        assert all(landed[s] < t_lost + 2.0 for s in others), run.station["events"]  # 1 Hz HBs
    # the lost vehicle hears no station: its own GCS failsafe lands it
    wait_all_disarmed(fleet, timeout=20)
    assert _failsafes(fleet) == [False, False, True, False, False, False]
    assert fleet.snapshot().mode == ("LAND",) * N


def test_a_link_that_comes_back_is_picked_up(clock, fleets, tmp_path):
    """Vehicle 3's own link goes silent for 3 s (mission time): lost, then picked up again;
    the station lands it with the others (before its failsafe would)."""
    ports = [free_udp_port() for _ in range(N)]
    relay = LossyRelay(ports[2], drop=0.0, delay=0.0, clock=clock)
    try:
        vehicle_urls = [f"udpout:127.0.0.1:{p}" for p in ports]
        vehicle_urls[2] = f"udpout:127.0.0.1:{relay.port}"
        fleet = fleets(vehicle_urls, count=N, plant=PointMassPlant(), time_scale=SCALE)
        mission = make_mission(
            [f"udpin:127.0.0.1:{p}" for p in ports], max_speed=0.5, loss_hold=3.0, lost_timeout=2.0
        )
        bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
        wait_flying(fleet)
        wait_transit(fleet)
        relay.drop = 1.0
        clock.sleep_until(clock.now() + 3.0)  # lost after 2 s; its failsafe would need 5 s
        relay.drop = 0.0
        run = bg.result()
    finally:
        relay.close()
    what = [(e["sysid"], e["what"]) for e in run.station["events"] if e["sysid"] == 3]
    assert (3, "lost") in what and (3, "link back") in what
    assert what.index((3, "lost")) < what.index((3, "link back"))
    wait_all_disarmed(fleet, timeout=20)
    assert not any(_failsafes(fleet))  # landed by the station, not by its failsafe
    assert 3 in _land_events(run)


def test_a_vehicle_that_stops_hearing_the_station_lands_by_its_failsafe(clock, fleets, tmp_path):
    """Vehicle 3 still talks but no longer hears the station: after FS_GCS_TIMEOUT its own
    failsafe lands it; the station sees it leave GUIDED and the others hold, then land."""
    ports = [free_udp_port() for _ in range(N)]
    relay = LossyRelay(ports[2], drop=0.0, delay=0.0, clock=clock)
    try:
        vehicle_urls = [f"udpout:127.0.0.1:{p}" for p in ports]
        vehicle_urls[2] = f"udpout:127.0.0.1:{relay.port}"
        fleet = fleets(vehicle_urls, count=N, plant=PointMassPlant(), time_scale=SCALE)
        mission = make_mission(
            [f"udpin:127.0.0.1:{p}" for p in ports], max_speed=0.5, retries=1
        )  # its LAND is never confirmed: fewer retries keep the test short
        bg = Background(lambda: fly_mission(mission, tmp_path / "flight", clock=clock), clock)
        wait_flying(fleet)
        wait_transit(fleet)
        relay.drop_to_vehicles = 1.0
        run = bg.result()
    finally:
        relay.close()
    events = [(e["sysid"], e["what"]) for e in run.station["events"]]
    assert run.station["lost"] == [3]
    assert (3, "lost") not in events  # it was heard all along
    landed = _land_events(run)
    assert all(landed[s] > landed[3] + 1.0 for s in landed if s != 3)  # after loss_hold
    wait_all_disarmed(fleet, timeout=20)
    assert _failsafes(fleet) == [False, False, True, False, False, False]


def _station_process(tmp_path, urls, **station):
    from flocking.scenarios.toml_io import dumps

    path = tmp_path / "mission.toml"
    path.write_text(dumps(mission_dict(urls, **station)))
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "flocking.cli", "gcs", str(path), "--out", str(tmp_path / "o")]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# realtime: the station is another process (`flocking gcs`), on its own wall clock; the
# vehicles run on the wall clock too (x{SCALE}), so the timeouts here are wall seconds
@pytest.mark.realtime
def test_a_killed_station_lands_every_vehicle_by_its_failsafe(fleets, tmp_path):
    fleet, urls = _shared(fleets)
    proc = _station_process(tmp_path, urls)
    try:
        wait_flying(fleet, timeout=40)
        t_kill = fleet.now()
        proc.kill()
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    wait_all_disarmed(fleet, timeout=20)
    assert all(_failsafes(fleet))
    assert fleet.snapshot().mode == ("LAND",) * N
    for ap in fleet.autopilots:  # FS_GCS_TIMEOUT (5 s) after the last heartbeat heard
        when = next(t for t, text in ap.events if text == "GCS Failsafe")
        assert when - ap.last_gcs_heartbeat == pytest.approx(5.0, abs=0.1)
        assert ap.last_gcs_heartbeat > t_kill - 1.5


# realtime: the station is another process (`flocking gcs`), on its own wall clock; the
# vehicles run on the wall clock too (x{SCALE}), so the timeouts here are wall seconds
@pytest.mark.realtime
def test_ctrl_c_lands_every_vehicle(fleets, tmp_path):
    fleet, urls = _shared(fleets)
    proc = _station_process(tmp_path, urls)
    try:
        wait_flying(fleet, timeout=40)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    assert proc.returncode == 130, err
    assert "landing every vehicle" in err
    snap = fleet.snapshot()
    assert not snap.armed.any() and snap.mode == ("LAND",) * N
    assert not any(_failsafes(fleet))  # the station landed them
    assert (tmp_path / "o" / "flight.tlog").stat().st_size > 0


@pytest.mark.slow
def test_a_lossy_slow_relay_still_flies_the_mission(fleets, tmp_path):
    """20% of packets dropped each way, 100 ms delay (at x2, so delays stay physical): every
    command goes through by retries, the formation is reached, nobody is declared lost."""
    station_port = free_udp_port()
    clock = LockstepClock(time_scale=2.0)  # the mission's: its 0.5 s command timeout is 1 s
    with clock.participant("test"):
        relay = LossyRelay(station_port, drop=0.2, delay=0.2, seed=3, clock=clock)  # [s] mission
        try:
            fleet = fleets(
                f"udpout:127.0.0.1:{relay.port}", count=N, plant=PointMassPlant(), clock=clock
            )
            mission = make_mission(
                [f"udpin:127.0.0.1:{station_port}"] * N, scale=2.0, retries=10, command_timeout=0.5
            )
            run = fly_mission(mission, tmp_path / "flight", clock=clock)
            assert relay.dropped > 100
        finally:
            relay.close()
    assert run.station["lost"] == []
    assert not [e for e in run.station["events"] if e["what"] == "lost"]
    assert run.result.log.t_reached is not None
    assert run.result.metrics["formation_rms_final"] < 0.1
    wait_all_disarmed(fleet, timeout=10)


def test_signed_station_flies_and_keeps_the_key_out_of_its_files(clock, fleets, tmp_path):
    key_file = tmp_path / "fleet.key"
    key_file.write_text("correct horse battery staple")
    fleet, urls = _shared(fleets, n=3)
    mission = make_mission(urls, tmp_path, signing_key_file="fleet.key")
    run = fly_mission(mission, tmp_path / "flight", clock=fleet.clock)
    assert all(v.signed for v in fleet.vehicles)
    assert run.result.log.t_reached is not None
    assert not fleet.snapshot().armed.any()
    from flocking.mavlink.signing import SecretKey

    secret = SecretKey.from_file(key_file).value
    for f in (tmp_path / "flight").iterdir():
        assert secret not in f.read_bytes(), f.name
    # the vehicles now drop anything unsigned: what the station sent was signed
    assert sum(v.rejected for v in fleet.vehicles) == 0
    np.testing.assert_array_less(0, run.fleet.sent)
