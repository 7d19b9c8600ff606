"""The mission clocks: the lockstep clock's order, when it moves, its deadlock error, and the
wall clock's scale."""

from __future__ import annotations

import threading
import time

import pytest

from flocking.base.clock import ClockDeadlock, LockstepClock, WallClock, run_parallel


def test_sleepers_wake_in_deadline_order_at_their_deadlines():
    clock = LockstepClock()
    woke: list[tuple[str, float]] = []
    lock = threading.Lock()

    def sleeper(name, times):
        def run():
            for t in times:
                clock.sleep_until(t)
                with lock:
                    woke.append((name, clock.now()))

        return run

    with clock.participant("test"):
        threads = [
            clock.start_thread(sleeper("a", [3.0, 7.0]), "a"),
            clock.start_thread(sleeper("b", [1.0, 5.0, 9.0]), "b"),
        ]
        for th in threads:
            clock.join(th)
    assert [t for _, t in woke] == [1.0, 3.0, 5.0, 7.0, 9.0]
    assert [n for n, _ in woke] == ["b", "a", "b", "a", "b"]
    assert all(th.error is None for th in threads)


def test_time_stands_still_while_a_participant_runs():
    clock = LockstepClock()
    seen: list[float] = []
    go = threading.Event()

    def busy():
        go.wait(5.0)  # not a clock wait: it is running, mission time is held
        seen.append(clock.now())

    def ticker():
        for k in range(1, 4):
            clock.sleep_until(float(k))

    with clock.participant("test"):
        th_busy = clock.start_thread(busy, "busy")
        th_tick = clock.start_thread(ticker, "ticker")
        time.sleep(0.2)  # wall time passes; mission time must not (the test thread runs)
        assert clock.now() == 0.0
        with clock.detached():
            time.sleep(0.2)  # the busy thread still runs: the ticker may not move time
            assert clock.now() == 0.0
        go.set()
        clock.join(th_busy)
        clock.join(th_tick)
    assert seen == [0.0]
    assert clock.now() == 3.0


def test_a_predicate_wait_sees_a_change_before_time_moves_on():
    clock = LockstepClock()
    state = {"x": 0}
    got: list[float] = []

    def writer():
        for k in range(1, 6):
            clock.sleep_until(float(k))
            state["x"] = k  # while running; visible once it waits again

    def reader():
        ok = clock.wait_for(lambda: state["x"] >= 3, 100.0)
        got.append((ok, clock.now()))

    with clock.participant("test"):
        threads = [clock.start_thread(writer, "writer"), clock.start_thread(reader, "reader")]
        for th in threads:
            clock.join(th)
    assert got == [(True, 3.0)]


def test_a_wait_times_out_at_its_deadline_in_mission_time():
    clock = LockstepClock(time_scale=5.0)
    with clock.participant("test"):
        assert clock.wait_for(lambda: False, 12.5) is False
        assert clock.now() == 12.5
        assert clock.from_wall(2.0) == 10.0


def test_io_loops_hold_time_until_they_poll_idle():
    clock = LockstepClock()
    io = clock.io("link", poll=0.005)
    moved: list[float] = []

    def sleeper():
        clock.sleep_until(1.0)
        moved.append(clock.now())

    with clock.participant("test"):
        th = clock.start_thread(sleeper, "sleeper")
        with clock.detached():
            time.sleep(0.1)
            assert moved == [] and clock.now() == 0.0  # the I/O loop has not polled
            token = io.begin()
            io.end(token, busy=True)  # it read something: another round first
            time.sleep(0.1)
            assert moved == []
            done = threading.Event()

            def idle_round():
                io.end(io.begin(), busy=False)  # idle: time moves; returns on the next change
                done.set()

            threading.Thread(target=idle_round, daemon=True).start()
            assert done.wait(2.0)
        clock.join(th)
        io.close()
    assert moved == [1.0]


def test_a_clock_where_nothing_can_run_raises_naming_the_participants():
    clock = LockstepClock(deadlock_after=0.3)
    errors: list[BaseException] = []

    def stuck():
        try:
            clock.wait_for(lambda: False, float("inf"))
        except ClockDeadlock as exc:
            errors.append(exc)

    th = clock.start_thread(stuck, "waits forever")
    assert th.finished.wait(5.0)
    assert len(errors) == 1
    assert "waits forever" in str(errors[0]) and "stuck at t = 0" in str(errors[0])


def test_run_parallel_returns_in_order_and_raises_the_first_error():
    clock = LockstepClock()

    def after(t, value):
        def fn():
            clock.sleep_until(t)
            if isinstance(value, Exception):
                raise value
            return value

        return fn

    with clock.participant("test"):
        assert run_parallel(clock, [after(3.0, "a"), after(1.0, "b")], "job") == ["a", "b"]
        assert clock.now() == 3.0
        with pytest.raises(KeyError, match="first"):
            run_parallel(
                clock, [after(5.0, KeyError("first")), after(4.0, ValueError("second"))], "job"
            )
        assert clock.now() == 5.0


def test_wall_clock_runs_time_scale_times_faster_than_the_wall():
    wall = [100.0]
    clock = WallClock(time_scale=20.0, source=lambda: wall[0])
    assert clock.now() == 0.0
    wall[0] = 100.25
    assert clock.now() == pytest.approx(5.0)
    assert clock.from_wall(0.5) == 10.0
    real = WallClock(time_scale=20.0)
    t0 = real.now()
    real.sleep_until(t0 + 2.0)  # 0.1 s of wall time
    assert real.now() >= t0 + 2.0


def test_wall_clock_wait_for_returns_on_notify_or_deadline():
    clock = WallClock(time_scale=10.0)
    flag = threading.Event()
    threading.Timer(0.05, lambda: (flag.set(), clock.notify())).start()
    assert clock.wait_for(flag.is_set, clock.now() + 50.0)
    t0 = clock.now()
    assert clock.wait_for(lambda: False, t0 + 0.5) is False
    assert clock.now() >= t0 + 0.5


def test_time_scale_must_be_positive():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="time_scale"):
            WallClock(bad)
        with pytest.raises(ValueError, match="time_scale"):
            LockstepClock(bad)
