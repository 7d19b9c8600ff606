"""A fault in a simulated vehicle's own thread (an unexpected exception, injected here by
patching a function that thread calls): the vehicle lands (or disarms on the ground) as a
failsafe would; ``flocking sitl`` then lands every vehicle and exits 1 with one line. Flown in
lockstep with a plain pymavlink station."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from test_sim_vehicle import ALT, take_off

from flocking.base.errors import ThreadFault
from flocking.quad.vehicle_plant import PointMassPlant
from flocking.sitl import cli as sitl_cli
from flocking.sitl import sim_vehicle
from flocking.sitl.sim_vehicle import PHYSICS, SimFleet
from mavtest import free_udp_port

N = 2


class Injected(RuntimeError):
    """The fault the tests inject."""


@pytest.fixture
def own_fleets(clock):
    """SimFleets on the test's clock, stopped afterwards (not the ``fleets`` fixture, which
    requires that no thread of theirs failed)."""
    made = []

    def make(url, count=N, **kw):
        kw.setdefault("plant", PointMassPlant())
        fleet = SimFleet(url, count=count, clock=clock, **kw).start()
        made.append(fleet)
        return fleet

    yield make
    for f in made:
        f.stop()
    for f in made:
        assert not any(v.endpoint.alive for v in f.vehicles)


def _flying(fleet, station, n=N):
    station.wait_vehicles(list(range(1, n + 1)))
    for s in range(1, n + 1):
        take_off(station, s)
    for s in range(1, n + 1):
        station.pump(15, lambda s=s: _at_altitude(station, s), "takeoff")


def _at_altitude(station, sysid) -> bool:
    local = station.local(sysid)
    return local is not None and abs(local.z + ALT) <= 0.05


def _wait(fleet, predicate, seconds: float, what: str) -> None:
    c = fleet.clock
    assert c.wait_for(predicate, c.now() + seconds), what


def _events(fleet, i):
    return [text for _, text in fleet.autopilots[i].events]


def _one_shot(orig, when):
    """``orig`` that raises Injected once, at the first call for which ``when()`` holds."""
    state = {"done": False}

    def faulty(*args, **kwargs):
        if not state["done"] and when():
            state["done"] = True
            raise Injected("injected fault")
        return orig(*args, **kwargs)

    return faulty


def test_a_vehicle_whose_link_thread_fails_lands(own_fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = own_fleets(f"udpout:127.0.0.1:{port}")
    _flying(fleet, st)
    ap = fleet.autopilots[1]
    ap.handle = _one_shot(ap.handle, lambda: True)  # vehicle 2's I/O thread, next message
    _wait(fleet, lambda: not fleet.snapshot().armed[1], 30.0, "vehicle 2 landed")
    fault = fleet.faults.first
    assert fault is not None and fault.thread == "sim vehicle 2 I/O"
    assert isinstance(fault.error, Injected) and not fleet.vehicles[1].endpoint.alive
    snap = fleet.snapshot()
    assert snap.mode[1] == "LAND" and snap.q[1, 2] == 0.0  # on the ground, below where it was
    assert "Internal Error Failsafe: its link stopped" in _events(fleet, 1)
    assert not any("GCS Failsafe" in text for text in _events(fleet, 1))  # not its GCS one
    # the other vehicle flies on, as it was told
    assert snap.armed[0] and snap.mode[0] == "GUIDED" and snap.q[0, 2] > ALT - 0.1
    assert fleet.error is None and fleet.vehicles[0].endpoint.alive


def test_a_physics_step_that_fails_once_lands_every_vehicle(
    own_fleets, station_factory, monkeypatch
):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = own_fleets(f"udpout:127.0.0.1:{port}")
    _flying(fleet, st)
    monkeypatch.setattr(PointMassPlant, "advance", _one_shot(PointMassPlant.advance, lambda: True))
    _wait(fleet, fleet.all_disarmed, 30.0, "every vehicle landed")
    assert isinstance(fleet.error, Injected) and fleet.faults.first.thread == PHYSICS
    snap = fleet.snapshot()
    assert snap.mode == ("LAND",) * N and (snap.q[:, 2] == 0.0).all()
    for i in range(N):
        assert "Internal Error Failsafe: physics fault" in _events(fleet, i)
        assert "Land complete, disarming" in _events(fleet, i)
    assert not fleet.physics_stopped


def test_a_physics_step_that_keeps_failing_but_moves_time_lands_every_vehicle(
    own_fleets, station_factory, monkeypatch
):
    """Vehicle 2's telemetry raises at every step, after the step has moved the vehicles and
    the time: the physics goes on, and every vehicle lands."""
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = own_fleets(f"udpout:127.0.0.1:{port}")
    _flying(fleet, st)
    second = fleet.vehicles[1]

    def emit(self, now):
        if self is second:
            raise Injected("injected fault")
        return orig(self, now)

    orig = sim_vehicle.SimVehicle.emit_telemetry
    monkeypatch.setattr(sim_vehicle.SimVehicle, "emit_telemetry", emit)
    _wait(fleet, fleet.all_disarmed, 30.0, "every vehicle landed")
    assert not fleet.physics_stopped and fleet.faults.first.thread == PHYSICS
    for i in range(N):
        assert "Land complete, disarming" in _events(fleet, i)
    assert (fleet.snapshot().q[:, 2] == 0.0).all()


def test_a_physics_that_cannot_step_stops_every_motor(own_fleets, station_factory, monkeypatch):
    """Every step fails and simulated time no longer moves: no landing can be simulated, so
    every vehicle is disarmed where it is and the physics thread ends."""
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = own_fleets(f"udpout:127.0.0.1:{port}")
    _flying(fleet, st)

    def broken(*args, **kwargs):
        raise Injected("injected fault")

    monkeypatch.setattr(PointMassPlant, "advance", broken)
    _wait(fleet, lambda: fleet.physics_stopped, 30.0, "the physics stopped")
    assert fleet.all_disarmed() and fleet._thread.finished.is_set()
    assert isinstance(fleet.error, Injected)
    for i in range(N):
        assert "Internal Error: physics stopped" in _events(fleet, i)


def test_flocking_sitl_lands_every_vehicle_and_exits_1(clock, station_factory, monkeypatch, capsys):
    """`flocking sitl` (on the test's lockstep clock): vehicle 2's I/O thread fails in flight;
    it lands, the command lands vehicle 1 too, stops, and exits 1 with one line."""
    from flocking.cli import main

    made = []

    class Recorded(SimFleet):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    monkeypatch.setattr(sim_vehicle, "SimFleet", Recorded)
    monkeypatch.setattr(sitl_cli, "WallClock", lambda scale: clock)
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    argv = ["sitl", "--count", str(N), "--connect", f"udpout:127.0.0.1:{port}"]
    argv += ["--plant", "point", "--status-every", "0", "--duration", "300"]
    out: dict = {}
    # the command's own thread: it waits in the clock while it runs (--duration 300 is mission
    # seconds, far past the flight: the fault ends it)
    thread = threading.Thread(target=lambda: out.setdefault("rc", main(argv)), daemon=True)
    thread.start()
    _wait_wall(clock, lambda: bool(made) and made[0].vehicles[-1].endpoint.alive)
    fleet = made[0]
    _flying(fleet, st)
    ap = fleet.autopilots[1]
    ap.handle = _one_shot(ap.handle, lambda: True)
    with clock.detached():
        thread.join(120)
    assert not thread.is_alive() and out["rc"] == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("flocking: error: sim vehicle 2 I/O thread failed at t = ")
    assert lines[0].endswith("Injected: injected fault; every vehicle landed and disarmed")
    snap = fleet.snapshot()
    assert not snap.armed.any() and np.all(snap.q[:, 2] == 0.0) and snap.mode == ("LAND",) * N
    assert "Internal Error Failsafe: flocking sitl stops" in _events(fleet, 0)


def _wait_wall(clock, predicate, seconds=60.0):
    """Until ``predicate()``, on the wall clock (the command starts its fleet in its own
    thread, which tells the clock nothing), holding no mission time back meanwhile."""
    end = time.monotonic() + seconds
    with clock.detached():
        while not predicate():
            assert time.monotonic() < end, "the command did not start its vehicles"
            time.sleep(0.01)


def test_the_fault_line_names_the_thread_and_the_exception():
    fault = ThreadFault("sim physics", ZeroDivisionError("float division by zero"), 2.5)
    fault.outcome = "every vehicle landed and disarmed"
    assert str(fault) == (
        "sim physics thread failed at t = 2.50 s: ZeroDivisionError: float division by zero; "
        "every vehicle landed and disarmed"
    )
