"""The clock that keeps pace with the vehicles' own (``station.clock = "vehicles"``), on a
wall clock the test moves by hand: mission time at the time scale while every vehicle keeps up,
at the slowest one's pace when one falls behind, never held by a silent vehicle, monotonic."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from flocking.base.vehicle_clock import VehicleClock
from flocking.gcs.vehicle_handle import VehicleHandle


class Wall:
    """A wall clock moved by the test."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def fly(clock, wall, rates, seconds, dt=0.01, silent=()):
    """Move the wall ``seconds`` in steps of ``dt``; vehicle k's clock runs ``rates[k]`` times
    the wall and reports at every step (but the ``silent`` ones); mission times read."""
    boot = [5.0 * (k + 1) for k in range(len(rates))]  # each booted at its own time
    times = []
    for _ in range(round(seconds / dt)):
        wall.t += dt
        for k, r in enumerate(rates):
            boot[k] += r * dt
            if k not in silent:
                clock.observe(k, boot[k])
        times.append(clock.now())
    return times, boot


def test_without_vehicles_it_is_the_wall_clock_scaled():
    wall = Wall()
    clock = VehicleClock(3.0, source=wall)
    wall.t += 2.0
    assert clock.now() == pytest.approx(6.0)
    assert clock.held == pytest.approx(0.0)


def test_vehicles_that_keep_up_never_hold_it():
    wall = Wall()
    clock = VehicleClock(3.0, source=wall)
    times, _ = fly(clock, wall, [3.0, 3.0, 3.0], 10.0)
    assert times[-1] == pytest.approx(30.0)
    assert clock.held == pytest.approx(0.0, abs=1e-9)


def test_a_vehicle_that_falls_behind_sets_the_pace():
    wall = Wall()
    clock = VehicleClock(3.0, lead=0.5, source=wall)
    times, _ = fly(clock, wall, [3.0, 1.6, 3.0], 20.0)
    # the slow vehicle was first heard 0.01 s of wall in, at mission time 0.03: mission time
    # is its clock since then, on mission time, plus the lead (not the wall's 60 s)
    assert times[-1] == pytest.approx(1.6 * 19.99 + 0.03 + 0.5)
    assert clock.held == pytest.approx(60.0 - times[-1])
    # and its pace is the slow vehicle's over the last ten seconds
    assert (times[-1] - times[-1001]) == pytest.approx(16.0, abs=1e-6)


def test_a_silent_vehicle_holds_it_no_longer_than_stale():
    wall = Wall()
    clock = VehicleClock(3.0, lead=0.5, stale=1.0, source=wall)
    fly(clock, wall, [3.0, 3.0], 1.0)
    t0 = clock.now()
    times, _ = fly(clock, wall, [3.0, 3.0], 5.0, silent={1})
    # vehicle 1 says nothing: it holds the clock lead s after its last report, until it has
    # been silent stale s; then the other, which keeps up, lets it run at 3 again
    assert times[-1] - t0 == pytest.approx(15.0 - (1.0 - 0.5), abs=0.03)  # 0.03: one step
    # all silent: held for at most lead, then free (a lost vehicle's silence keeps counting)
    t1 = clock.now()
    times, _ = fly(clock, wall, [3.0, 3.0], 2.0, silent={0, 1})
    assert times[-1] - t1 >= 6.0 - 1.0 - 1e-9


def test_a_vehicle_whose_clock_stands_still_holds_it_no_longer_than_stale():
    wall = Wall()
    clock = VehicleClock(3.0, lead=0.5, stale=1.0, source=wall)
    fly(clock, wall, [3.0], 1.0)
    t0 = clock.now()
    times, _ = fly(clock, wall, [0.0], 2.0)  # it keeps sending, always the same time
    assert times[-1] - t0 == pytest.approx(6.0 - (1.0 - 0.5), abs=0.03)


def test_a_rebooted_vehicle_is_put_on_mission_time_again():
    wall = Wall()
    clock = VehicleClock(2.0, source=wall)
    fly(clock, wall, [2.0], 1.0)
    t0 = clock.now()
    wall.t += 0.01
    clock.observe(0, 0.01)  # its clock went back: it booted again
    times, _ = fly(clock, wall, [2.0], 1.0)
    assert times[-1] - t0 == pytest.approx(2.02, abs=0.03)


def test_wall_time_of_inverts_now():
    wall = Wall()
    clock = VehicleClock(3.0, source=wall)
    readings = []
    boot = 1.0
    for k in range(600):
        wall.t += 0.01
        boot += (3.0 if k < 200 or k >= 400 else 1.0) * 0.01  # slow in the middle
        clock.observe("v", boot)
        readings.append((clock.now(), wall.t))
    for t, w in readings[::37]:
        assert clock.wall_time_of(t) == pytest.approx(w, abs=0.021)


@settings(max_examples=60, deadline=None)
@given(
    rates=st.lists(st.floats(0.0, 3.0), min_size=1, max_size=4),
    steps=st.lists(st.floats(0.001, 0.2), min_size=5, max_size=60),
    drop=st.integers(0, 3),
)
def test_monotonic_and_never_far_ahead_of_a_vehicle_heard(rates, steps, drop):
    wall = Wall()
    lead, stale, scale = 0.5, 1.0, 3.0
    clock = VehicleClock(scale, lead=lead, stale=stale, source=wall)
    boot = [10.0] * len(rates)
    first: dict[int, tuple[float, float]] = {}
    heard: dict[int, float] = {}
    reading: dict[int, float] = {}
    last = clock.now()
    for k, dt in enumerate(steps):
        wall.t += dt
        for i, r in enumerate(rates):
            boot[i] += r * dt
            if (k + i) % 4 != drop:
                if i not in first:
                    first[i] = (boot[i], clock.now())
                if i not in reading or boot[i] > reading[i]:  # a reading that moved: heard
                    heard[i], reading[i] = wall.t, boot[i]
                clock.observe(i, boot[i])
        t = clock.now()
        assert t >= last
        last = t
        for i, (b0, t0) in first.items():
            if (wall.t - heard[i]) * scale <= stale:  # heard lately: mission time near its
                assert t <= reading[i] - b0 + t0 + lead + 1e-9


def test_a_handle_tells_the_clock_its_vehicle_time():
    wall = Wall()
    clock = VehicleClock(3.0, lead=0.5, source=wall)

    class Link:
        url = "test:"

    handle = VehicleHandle(Link(), 1, clock=clock)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def report(boot_ms):
        msg = mavlink.MAVLink_attitude_message(boot_ms, 0, 0, 0, 0, 0, 0)
        msg.pack(mav)  # sets the source ids the handle reads
        handle.deliver(msg)

    report(1000)
    for k in range(1, 301):  # 3 s of wall; the vehicle's clock runs at 1
        wall.t += 0.01
        report(1000 + 10 * k)
    # its 3 s since first heard, plus the lead (less the last report's step: the handle read
    # the clock before it told it)
    assert 3.0 + 0.5 - 0.01 - 1e-9 <= clock.now() <= 3.0 + 0.5


def test_a_sleep_the_vehicles_hold_does_not_spin(monkeypatch):
    """Held a microsecond short of its deadline, a sleep waits at least min_wait each time."""
    import time as time_module

    wall = Wall()
    clock = VehicleClock(3.0, lead=0.5, source=wall)
    clock.observe("v", 1.0)  # heard at mission time 0; the clock may run 0.5 s past it
    slept = []

    def sleep(seconds):
        # a held wait's sleep may not be shorter than a millisecond (it would spin), and the
        # wait must end once the vehicle's clock has moved on
        assert seconds >= 0.001, f"a sleep of {seconds:g} s: the held wait spins"
        assert len(slept) < 1000, "the wait did not end"
        slept.append(seconds)
        wall.t += seconds
        if len(slept) == 50:  # the vehicle's clock moves on: the deadline comes
            clock.observe("v", 2.0)

    monkeypatch.setattr(time_module, "sleep", sleep)
    clock.sleep_until(0.5 + 1e-6)
    assert len(slept) >= 50
