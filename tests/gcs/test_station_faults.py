"""A fault in one of the station's own threads (an unexpected exception, injected here by
patching a function that thread calls): the station ends the mission, lands every vehicle it
still hears, writes what it has and raises one ThreadFault naming the thread; ``flocking gcs``
exits 1 with one line. Flown in lockstep against simulated vehicles."""

from __future__ import annotations

import io
import json
import threading

import matplotlib
import pytest
from stationtest import make_mission, mission_dict, wait_all_disarmed
from test_station_wsn import EKF_SOURCES, wsn_fleet, wsn_mission

import flocking.formation.mission as formation_mission
import flocking.gcs.station as station_module
import flocking.gcs.status as status_module
import flocking.gcs.wsn_nav as wsn_module
from flocking.base.errors import ThreadFault
from flocking.gcs.link import Link
from flocking.gcs.mavlink_fleet import SENDER, MavlinkFleet
from flocking.gcs.station import FAULT, TLOG, fly_mission
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import free_udp_port, mavutil

matplotlib.use("Agg")

CLOCK_SCALE = 5.0  # the missions' station.time_scale: wall-second timeouts alike
N = 3


class Injected(RuntimeError):
    """The fault the tests inject."""


def _port_each(fleets, n=N):
    ports = [free_udp_port() for _ in range(n)]
    fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=n, plant=PointMassPlant())
    return fleet, [f"udpin:127.0.0.1:{p}" for p in ports]


def flying(fleet, height=1.0) -> bool:
    """Every simulated vehicle above ``height`` [m] (their truth): the mission is under way."""
    return bool((fleet.snapshot().q[:, 2] > height).all())


def fails_in_flight(fleet, orig, thread: str | None = None):
    """``orig`` that raises Injected once the vehicles fly (in ``thread`` only, if named)."""

    def faulty(*args, **kwargs):
        if (thread is None or threading.current_thread().name == thread) and flying(fleet):
            raise Injected("injected fault")
        return orig(*args, **kwargs)

    return faulty


def _failsafes(fleet):
    return [any(text == "GCS Failsafe" for _, text in ap.events) for ap in fleet.autopilots]


def _tlog_messages(path) -> int:
    back = mavutil.mavlink_connection(str(path))
    count = 0
    while back.recv_match() is not None:
        count += 1
    back.close()
    return count


def _assert_down(fleet, station_landed):
    """Every simulated vehicle on the ground and disarmed, by its own state; those in
    ``station_landed`` by the station (no GCS failsafe), the others by their failsafe."""
    wait_all_disarmed(fleet, timeout=20)
    snap = fleet.snapshot()
    assert not snap.armed.any() and (snap.q[:, 2] < 0.05).all()
    assert snap.mode == ("LAND",) * fleet.snapshot().armed.size
    assert [not f for f in _failsafes(fleet)] == station_landed


def _assert_partial_folder(out, thread):
    """The run folder after a fault in flight: a whole .tlog and fault.json, no complete.json,
    no temporary files."""
    assert not (out / "complete.json").exists()
    assert sorted(p.name for p in out.iterdir()) == sorted([FAULT, TLOG])
    record = json.loads((out / FAULT).read_text())
    assert record["thread"] == thread and record["error"] == "Injected: injected fault"
    assert record["t"] > 0 and "landed every vehicle it still hears" in record["outcome"]
    assert _tlog_messages(out / TLOG) > 100  # parsed to its end: no torn message
    return record


def _fly_faulted(fleet, mission, out, **kw) -> ThreadFault:
    with pytest.raises(ThreadFault) as err:
        fly_mission(mission, out, clock=fleet.clock, **kw)
    assert "\n" not in str(err.value)
    return err.value


def test_a_failed_setpoint_sender_lands_every_vehicle(clock, fleets, tmp_path, monkeypatch):
    fleet, urls = _port_each(fleets)
    monkeypatch.setattr(
        MavlinkFleet,
        "_send_target",
        fails_in_flight(fleet, MavlinkFleet._send_target, thread=SENDER),
    )
    fault = _fly_faulted(fleet, make_mission(urls), tmp_path / "flight")
    assert fault.thread == SENDER and isinstance(fault.error, Injected)
    assert str(fault).startswith(f"{SENDER} thread failed at t = ")
    assert "Injected: injected fault" in str(fault)
    _assert_down(fleet, [True] * N)
    _assert_partial_folder(tmp_path / "flight", SENDER)


def test_a_failed_status_printer_lands_every_vehicle(clock, fleets, tmp_path, monkeypatch):
    fleet, urls = _port_each(fleets)
    lines = status_module.status_lines
    monkeypatch.setattr(status_module, "status_lines", fails_in_flight(fleet, lines))
    stream = io.StringIO()
    mission = make_mission(urls, status_every=0.2)
    fault = _fly_faulted(fleet, mission, tmp_path / "flight", status_stream=stream)
    assert fault.thread == "station status" and isinstance(fault.error, Injected)
    assert "sysid" in stream.getvalue()  # it printed before it failed
    _assert_down(fleet, [True] * N)
    _assert_partial_folder(tmp_path / "flight", "station status")


def test_a_failed_wsn_estimator_lands_every_vehicle(clock, fleets, tmp_path, monkeypatch):
    fleet, urls = wsn_fleet(fleets, n=N)
    estimate = wsn_module.estimate_positions
    monkeypatch.setattr(wsn_module, "estimate_positions", fails_in_flight(fleet, estimate))
    mission = wsn_mission(urls, set_params={"FS_GCS_ENABLE": 5, **EKF_SOURCES})
    fault = _fly_faulted(fleet, mission, tmp_path / "flight")
    assert fault.thread == "station WSN" and isinstance(fault.error, Injected)
    # without fixes each EKF gives up too (it would land them itself); the station's LAND
    # came first or with it, and no GCS failsafe was needed
    _assert_down(fleet, [True] * N)
    _assert_partial_folder(tmp_path / "flight", "station WSN")


def test_a_failed_link_lands_the_others_and_leaves_its_vehicle_to_its_failsafe(
    clock, fleets, tmp_path, monkeypatch
):
    fleet, urls = _port_each(fleets)
    dying = urls[1]  # vehicle 2's link
    orig = Link._on_message

    def on_message(self, ep, msg):
        if self.url == dying and flying(fleet):
            raise Injected("injected fault")
        return orig(self, ep, msg)

    monkeypatch.setattr(Link, "_on_message", on_message)
    thread = f"station link {dying} I/O"
    fault = _fly_faulted(fleet, make_mission(urls), tmp_path / "flight")
    assert fault.thread == thread and isinstance(fault.error, Injected)
    assert "vehicles [2] not heard: left to their own failsafe" in str(fault)
    # vehicles 1 and 3 landed by the station; vehicle 2, which no longer hears it, by its
    # own GCS failsafe (FS_GCS_ENABLE 5)
    _assert_down(fleet, [True, False, True])
    _assert_partial_folder(tmp_path / "flight", thread)


def test_a_failed_mission_thread_lands_every_vehicle(clock, fleets, tmp_path, monkeypatch):
    fleet, urls = _port_each(fleets)
    rms = formation_mission.formation_rms
    monkeypatch.setattr(formation_mission, "formation_rms", fails_in_flight(fleet, rms))
    fault = _fly_faulted(fleet, make_mission(urls), tmp_path / "flight")
    assert fault.thread == station_module.MISSION_THREAD and isinstance(fault.error, Injected)
    _assert_down(fleet, [True] * N)
    _assert_partial_folder(tmp_path / "flight", station_module.MISSION_THREAD)


def test_a_fault_while_landing_keeps_the_whole_flight(clock, fleets, tmp_path, monkeypatch):
    """The status printer fails once the mission is over and the vehicles land: the flight's
    record is whole, so the folder is complete, and records the fault."""
    fleet, urls = _port_each(fleets)
    lines = status_module.status_lines

    def faulty(f):
        if any(h.mode == "LAND" for h in f.handles):
            raise Injected("injected fault")
        return lines(f)

    monkeypatch.setattr(status_module, "status_lines", faulty)
    mission = make_mission(urls, status_every=0.2)
    out = tmp_path / "flight"
    fault = _fly_faulted(fleet, mission, out, status_stream=io.StringIO())
    assert fault.thread == "station status"
    assert str(fault).endswith(f"{out} is complete")
    _assert_down(fleet, [True] * N)
    marker = json.loads((out / "complete.json").read_text())
    assert {FAULT, TLOG, "metrics.json", "trajectory.npz"} <= set(marker["files"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["station"]["fault"]["thread"] == "station status"
    assert metrics["station"]["fault"]["error"] == "Injected: injected fault"
    assert metrics["formation_rms_final"] < 0.1  # the mission itself was flown to its end


def _raise(*args, **kwargs):
    raise Injected("injected fault")


def test_a_fault_before_takeoff_flies_nothing(clock, fleets, tmp_path, monkeypatch):
    """The setpoint sender fails as it starts (after preflight): nothing takes off; the
    folder holds the .tlog and the fault."""
    fleet, urls = _port_each(fleets)
    monkeypatch.setattr(MavlinkFleet, "_stream", _raise)
    out = tmp_path / "flight"
    with pytest.raises(ThreadFault, match="station setpoints thread failed") as err:
        fly_mission(make_mission(urls), out, clock=fleet.clock)
    assert "nothing had taken off" in str(err.value)
    assert not any("Arming motors" in text for ap in fleet.autopilots for _, text in ap.events)
    assert sorted(p.name for p in out.iterdir()) == sorted([FAULT, TLOG])


def test_a_fault_in_preflight_is_the_fault_not_a_refusal(clock, fleets, tmp_path, monkeypatch):
    """The WSN estimator fails on its first fix, in preflight: the check that waits for the
    fixes gives up, but what is reported is the thread's fault (exit 1, not a refusal);
    nothing is armed, nothing written."""
    fleet, urls = wsn_fleet(fleets, n=N)
    monkeypatch.setattr(wsn_module, "estimate_positions", _raise)
    mission = wsn_mission(urls, set_params={"FS_GCS_ENABLE": 5, **EKF_SOURCES})
    out = tmp_path / "flight"
    with pytest.raises(ThreadFault, match="station WSN thread failed") as err:
        fly_mission(mission, out, clock=fleet.clock)
    assert "nothing had taken off; nothing written" in str(err.value)
    assert not fleet.snapshot().armed.any()
    assert not out.exists()


def test_flocking_gcs_exits_1_with_one_line(clock, fleets, tmp_path, monkeypatch, capsys):
    """The command line: the fault is one ``flocking: error:`` line naming the thread and the
    exception, exit code 1, no traceback anywhere."""
    from flocking.cli import main
    from flocking.scenarios.toml_io import dumps

    fleet, urls = _port_each(fleets)
    monkeypatch.setattr(
        MavlinkFleet,
        "_send_target",
        fails_in_flight(fleet, MavlinkFleet._send_target, thread=SENDER),
    )
    fly = station_module.fly_mission  # the command's own clock is the wall clock: ours here
    monkeypatch.setattr(
        station_module,
        "fly_mission",
        lambda m, out, clock=None, **kw: fly(m, out, clock=fleet.clock, **kw),
    )
    path = tmp_path / "mission.toml"
    path.write_text(dumps(mission_dict(urls)))
    out = tmp_path / "o"
    code = main(["gcs", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith("flocking: error:")]
    assert len(errors) == 1, err
    assert errors[0].startswith(f"flocking: error: {SENDER} thread failed at t = ")
    assert "Injected: injected fault" in errors[0] and "landed every vehicle" in errors[0]
    _assert_down(fleet, [True] * N)
    _assert_partial_folder(out, SENDER)
