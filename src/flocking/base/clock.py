"""Mission time: one clock shared by everything that runs in it.

The ground station, its I/O threads, the simulated vehicles and the WSN estimator read the
time, sleep and wait with deadlines on one :class:`Clock`:

- :class:`WallClock` is the monotonic wall clock times ``time_scale`` (mission seconds per wall
  second: 1 for real vehicles, the simulated vehicles' factor otherwise). For real flights
  and for tests across processes.
- :class:`LockstepClock` is simulated time for tests in one process. Mission time stands still
  while any participant runs and moves, to the earliest time some participant waits for,
  only when every participant waits in the clock and the message traffic is quiescent; so
  a test's result does not depend on how loaded the machine is (a stalled thread stalls the
  mission with it).

Participants are the threads that act in mission time (:meth:`Clock.start_thread`,
:meth:`Clock.participant`) and the I/O loops of the connections between them
(:meth:`Clock.io`). The traffic is quiescent when every I/O loop has made an idle poll
(nothing read, nothing to send) that began after the last message sent or read anywhere and
after the last participant stopped running: a loopback UDP or TCP send has reached the
receiver's socket buffer when it returns, so such an idle round means that everything sent
has been read and handled.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

INF = math.inf


class ClockDeadlock(RuntimeError):
    """A lockstep clock whose every participant waits with no deadline (nothing can run)."""


class ClockThread(threading.Thread):
    """A thread of a clock's participant; ``finished`` is set (in mission time, before the
    participant leaves the clock) once its target has returned or raised."""

    finished: threading.Event
    error: BaseException | None


class IoPacer(Protocol):
    """How one I/O loop polls its connection (:meth:`Clock.io`).

    Each round: ``token = begin()``; read with ``read_timeout`` [s wall], handle, write what
    is queued; then ``end(token, busy, wake)``. ``kick()`` (from any thread) says something
    was queued for the loop to write; ``close()`` when the loop ends.
    """

    read_timeout: float

    def begin(self) -> int:
        """Start a round; returns the token that :meth:`end` takes."""
        ...

    def end(self, token: int, busy: bool, wake: float = INF) -> None:
        """End the round of ``token``: ``busy`` when it read or wrote, ``wake`` [s mission] the
        next time the loop has work of its own."""
        ...

    def kick(self) -> None:
        """Something was queued for the loop to write (safe from any thread)."""
        ...

    def close(self) -> None:
        """The loop has ended; it no longer holds mission time back."""
        ...


class Clock(Protocol):
    """Mission time [s] and waits in it.

    Attributes
    ----------
    time_scale : float
        Mission seconds per wall second (a :class:`LockstepClock`'s is nominal: the factor
        a wall clock would run at, used only by :meth:`from_wall`).
    """

    time_scale: float

    def now(self) -> float:
        """Mission time now [s]."""
        ...

    def from_wall(self, seconds: float) -> float:
        """The mission duration [s] that ``seconds`` of wall time stand for (a timeout set for
        a real link's round trip)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at mission time ``t`` [s] (at once if it has passed)."""
        ...

    def wait_for(self, predicate: Callable[[], bool], deadline: float) -> bool:
        """Wait until ``predicate()`` holds (True) or mission time reaches ``deadline`` [s]
        (False). The predicate is checked again after every :meth:`notify` and every
        message handled; it must only read state."""
        ...

    def notify(self) -> None:
        """State that waiting predicates read has changed."""
        ...

    def start_thread(self, target: Callable[[], Any], name: str) -> ClockThread:
        """Start ``target`` in a daemon thread that is a participant of the clock."""
        ...

    def join(self, thread: ClockThread, deadline: float = INF) -> bool:
        """Wait (mission time) until ``thread``'s target has finished."""
        ...

    def participant(self, name: str) -> contextlib.AbstractContextManager:
        """Make the calling thread a participant while inside (nestable)."""
        ...

    def detached(self) -> contextlib.AbstractContextManager:
        """While inside, the calling participant does not hold mission time back (for waits
        outside the clock, such as joining a thread that is not a participant)."""
        ...

    def io(self, name: str, poll: float) -> IoPacer:
        """The pacer of one I/O loop that would wait ``poll`` [s wall] for input."""
        ...


def _make_thread(clock: Clock, target: Callable[[], Any], name: str, wrap) -> ClockThread:
    def run() -> None:
        with wrap():
            try:
                target()
            except BaseException as exc:
                thread.error = exc
                raise
            finally:
                thread.finished.set()
                clock.notify()

    thread = ClockThread(target=run, name=name, daemon=True)
    thread.finished = threading.Event()
    thread.error = None
    return thread


def run_parallel(clock: Clock, fns: Sequence[Callable[[], Any]], name: str) -> list:
    """Run every function at once, each in a participant thread; their results in order.
    The first exception in ``fns``'s order is raised once every one has finished."""
    results: list = [None] * len(fns)
    errors: list[BaseException | None] = [None] * len(fns)

    def job(k: int) -> Callable[[], None]:
        def run() -> None:
            try:
                results[k] = fns[k]()
            except BaseException as exc:  # handed to the caller
                errors[k] = exc

        return run

    threads = [clock.start_thread(job(k), f"{name} {k}") for k in range(len(fns))]
    for t in threads:
        clock.join(t)
    for err in errors:
        if err is not None:
            raise err
    return results


# ---------------------------------------------------------------------------- wall clock
class _WallIo:
    def __init__(self, poll: float):
        self.read_timeout = poll

    def begin(self) -> int:
        return 0

    def end(self, token: int, busy: bool, wake: float = INF) -> None:
        pass  # the read's timeout was the wait

    def kick(self) -> None:
        pass

    def close(self) -> None:
        pass


class WallClock:
    """The monotonic wall clock, scaled: ``now() = time_scale * (monotonic() - start)``.

    Parameters
    ----------
    time_scale : float
        Mission seconds per wall second (> 0).
    poll : float, [s] wall
        Longest wait between two checks of a :meth:`wait_for` predicate when no
        :meth:`notify` comes.
    source : callable() -> float, [s]
        The wall clock read (``time.monotonic``; another one in tests of the clock).
    """

    def __init__(
        self,
        time_scale: float = 1.0,
        poll: float = 0.01,
        source: Callable[[], float] = time.monotonic,
    ):
        time_scale = float(time_scale)
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f"time_scale must be finite and > 0, got {time_scale!r}")
        self.time_scale = time_scale
        self.poll = float(poll)
        self._source = source
        self._wall0 = source()
        self._cond = threading.Condition()
        self._gen = 0

    def __repr__(self) -> str:
        return f"WallClock(time_scale={self.time_scale:g})"

    def now(self) -> float:
        """Mission time now [s]; see :meth:`Clock.now`."""
        return (self._source() - self._wall0) * self.time_scale

    def wall_time_of(self, t: float) -> float:
        """The wall clock's own reading (``time.monotonic`` by default) [s] at mission time
        ``t`` [s]: to match what another program stamped on the wall clock (SITL's truth)."""
        return self._wall0 + t / self.time_scale

    def from_wall(self, seconds: float) -> float:
        """Mission seconds for ``seconds`` of wall time; see :meth:`Clock.from_wall`."""
        return seconds * self.time_scale

    #: [s] wall: the shortest sleep or wait (0: as long as the time left; a clock that can be
    #: held sets one, so that a wait it holds does not spin)
    min_wait = 0.0

    def sleep_until(self, t: float) -> None:
        """Return at mission time ``t`` [s]; see :meth:`Clock.sleep_until`."""
        while True:
            left = t - self.now()
            if left <= 0:
                return
            time.sleep(max(left / self.time_scale, self.min_wait))

    def wait_for(self, predicate: Callable[[], bool], deadline: float) -> bool:
        """Wait for ``predicate`` or ``deadline`` [s]; see :meth:`Clock.wait_for`."""
        while True:
            with self._cond:
                gen = self._gen
            if predicate():
                return True
            left = (deadline - self.now()) / self.time_scale
            if left <= 0:
                return False
            with self._cond:
                if self._gen == gen:
                    self._cond.wait(min(max(left, self.min_wait), self.poll))

    def notify(self) -> None:
        """Say that waited-on state changed; see :meth:`Clock.notify`."""
        with self._cond:
            self._gen += 1
            self._cond.notify_all()

    def start_thread(self, target: Callable[[], Any], name: str) -> ClockThread:
        """Start ``target`` as a participant thread; see :meth:`Clock.start_thread`."""
        thread = _make_thread(self, target, name, contextlib.nullcontext)
        thread.start()
        return thread

    def join(self, thread: ClockThread, deadline: float = INF) -> bool:
        """Wait until ``thread`` has finished; see :meth:`Clock.join`."""
        return self.wait_for(thread.finished.is_set, deadline)

    def participant(self, name: str) -> contextlib.AbstractContextManager:
        """The calling thread as a participant; see :meth:`Clock.participant`."""
        return contextlib.nullcontext()

    def detached(self) -> contextlib.AbstractContextManager:
        """The calling participant holds no time back; see :meth:`Clock.detached`."""
        return contextlib.nullcontext()

    def io(self, name: str, poll: float) -> IoPacer:
        """The pacer of one I/O loop; see :meth:`Clock.io`."""
        return _WallIo(poll)


# ---------------------------------------------------------------------------- lockstep clock
class _Party:
    """One participant: a thread (``io`` False) or an I/O loop (``io`` True)."""

    __slots__ = ("name", "io", "blocked", "wake", "seen", "kicked", "cond", "depth", "what")

    def __init__(self, name: str, io: bool, lock: threading.Lock):
        self.name = name
        self.io = io
        self.blocked = False  # waiting in the clock (else: running, mission time held)
        self.wake = INF  # mission time it waits for
        self.seen: int | None = None  # generation its predicate / idle poll saw
        self.kicked = False  # an I/O loop with something queued to write
        self.cond = threading.Condition(lock)
        self.depth = 0
        self.what = "running"

    def describe(self) -> str:
        return f"{self.name} ({self.what})"


class _LockstepIo:
    def __init__(self, clock: LockstepClock, party: _Party):
        self.read_timeout = 0.0
        self._clock = clock
        self._party = party
        self._closed = False

    def begin(self) -> int:
        with self._clock._lock:
            self._party.kicked = False
            self._party.blocked = False
            return self._clock._gen

    def end(self, token: int, busy: bool, wake: float = INF) -> None:
        c, p = self._clock, self._party
        with c._lock:
            if self._closed:
                return
            if busy:
                c._changed()
                return
            if c._gen != token or p.kicked:
                return
            p.blocked, p.wake, p.seen, p.what = True, wake, token, "idle poll"
            c._advance()
            while p.blocked and p.seen >= c._gen and not p.kicked and not self._closed:
                c._wait(p)
            p.blocked = False

    def kick(self) -> None:
        with self._clock._lock:
            self._party.kicked = True
            self._party.cond.notify()

    def close(self) -> None:
        with self._clock._lock:
            if self._closed:
                return
            self._closed = True
            self._party.cond.notify()
        self._clock._leave(self._party)


class LockstepClock:
    """Simulated mission time that moves only when every participant waits in it.

    Time moves, to the earliest deadline any participant waits for, when every participant
    thread waits in the clock (:meth:`sleep_until`, :meth:`wait_for`, :meth:`join`, or
    :meth:`detached`) with its predicate checked since the last change, and every I/O loop
    has polled idle since the last change (a message read or written, a participant that
    stopped running, a :meth:`notify`). Threads that are not participants do not hold time
    back: a wait from one makes it a participant for the wait only.

    When every participant waits with no deadline and nothing changes for ``deadlock_after``
    wall seconds, every wait raises :class:`ClockDeadlock` naming the participants and what
    each waits for.

    Parameters
    ----------
    time_scale : float
        Nominal mission seconds per wall second (:meth:`from_wall` only).
    start : float, [s]
        Mission time at creation.
    deadlock_after : float, [s] wall
    """

    def __init__(self, time_scale: float = 1.0, start: float = 0.0, deadlock_after: float = 2.0):
        time_scale = float(time_scale)
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f"time_scale must be finite and > 0, got {time_scale!r}")
        self.time_scale = time_scale
        self.deadlock_after = float(deadlock_after)
        self._lock = threading.Lock()
        self._t = float(start)
        self._gen = 0
        self._parties: list[_Party] = []
        self._threads: dict[int, _Party] = {}
        self._stuck: tuple[int, float] | None = None  # (generation, wall time) all waited
        self._error: ClockDeadlock | None = None
        self.advances = 0

    def __repr__(self) -> str:
        return f"LockstepClock(t={self._t:g}, participants={len(self._parties)})"

    # ------------------------------------------------------------------ the protocol
    def now(self) -> float:
        """Mission time now [s]; see :meth:`Clock.now`."""
        return self._t

    def from_wall(self, seconds: float) -> float:
        """Mission seconds for ``seconds`` of wall time; see :meth:`Clock.from_wall`."""
        return seconds * self.time_scale

    def sleep_until(self, t: float) -> None:
        """Return at mission time ``t`` [s]; see :meth:`Clock.sleep_until`."""
        self._block(None, t, f"sleep until {t:g}")

    def wait_for(self, predicate: Callable[[], bool], deadline: float) -> bool:
        """Wait for ``predicate`` or ``deadline`` [s]; see :meth:`Clock.wait_for`."""
        return self._block(predicate, deadline, f"a condition, deadline {deadline:g}")

    def notify(self) -> None:
        """Say that waited-on state changed; see :meth:`Clock.notify`."""
        with self._lock:
            self._changed()

    def start_thread(self, target: Callable[[], Any], name: str) -> ClockThread:
        """Start ``target`` as a participant thread; see :meth:`Clock.start_thread`."""
        party = _Party(name, False, self._lock)
        with self._lock:
            self._parties.append(party)  # registered before it starts: no time moves

        @contextlib.contextmanager
        def joined() -> Iterator[None]:
            with self._lock:
                party.depth = 1
                self._threads[threading.get_ident()] = party
            try:
                yield
            finally:
                with self._lock:
                    self._threads.pop(threading.get_ident(), None)
                self._leave(party)

        thread = _make_thread(self, target, name, joined)
        try:
            thread.start()
        except BaseException:
            self._leave(party)
            raise
        return thread

    def join(self, thread: ClockThread, deadline: float = INF) -> bool:
        """Wait until ``thread`` has finished; see :meth:`Clock.join`."""
        return self.wait_for(thread.finished.is_set, deadline)

    @contextlib.contextmanager
    def participant(self, name: str) -> Iterator[None]:
        """The calling thread as a participant; see :meth:`Clock.participant`."""
        ident = threading.get_ident()
        with self._lock:
            party = self._threads.get(ident)
            if party is None:
                party = self._threads[ident] = _Party(name, False, self._lock)
                self._parties.append(party)
            party.depth += 1
        try:
            yield
        finally:
            with self._lock:
                party.depth -= 1
                last = party.depth == 0
                if last:
                    self._threads.pop(ident, None)
            if last:
                self._leave(party)

    @contextlib.contextmanager
    def detached(self) -> Iterator[None]:
        """The calling participant holds no time back; see :meth:`Clock.detached`."""
        with self._lock:
            party = self._threads.get(threading.get_ident())
            if party is not None:
                party.blocked, party.wake, party.seen, party.what = True, INF, None, "detached"
                self._changed()
                self._advance()
        try:
            yield
        finally:
            if party is not None:
                with self._lock:
                    party.blocked, party.what = False, "running"

    def io(self, name: str, poll: float) -> IoPacer:
        """The pacer of one I/O loop; see :meth:`Clock.io`."""
        party = _Party(name, True, self._lock)
        with self._lock:
            self._parties.append(party)
        return _LockstepIo(self, party)

    # ------------------------------------------------------------------ inside (lock held)
    def participants(self) -> list[str]:
        """Every participant and what it is doing (for error messages)."""
        with self._lock:
            return [p.describe() for p in self._parties]

    def _quiet(self, p: _Party) -> bool:
        return p.blocked and not p.kicked and (p.seen is None or p.seen >= self._gen)

    def _changed(self) -> None:
        """Something waiters may read changed: predicates are checked, I/O loops poll."""
        self._gen += 1
        self._stuck = None
        for p in self._parties:
            if p.blocked and p.seen is not None:
                p.cond.notify()

    def _advance(self) -> None:
        """Move to the earliest deadline if every participant is quiet."""
        if self._error is not None or not self._parties:
            return
        if not all(self._quiet(p) for p in self._parties):
            return
        wake = min(p.wake for p in self._parties)
        if wake == INF:
            if self._stuck is None or self._stuck[0] != self._gen:
                self._stuck = (self._gen, time.monotonic())
            return
        if wake > self._t:
            self._t = wake
            self.advances += 1
        for p in self._parties:
            if p.wake <= self._t:
                p.blocked = False
                p.cond.notify()

    def _wait(self, p: _Party) -> None:
        """One wait of ``p`` (lock held); raises a deadlock found meanwhile."""
        p.cond.wait(0.25)
        if self._error is None and self._stuck is not None:
            gen, since = self._stuck
            if gen == self._gen and time.monotonic() - since > self.deadlock_after:
                names = "; ".join(q.describe() for q in self._parties)
                self._error = ClockDeadlock(
                    f"lockstep clock stuck at t = {self._t:g} s: every participant waits "
                    f"with no deadline and nothing changes: {names}"
                )
                for q in self._parties:
                    q.cond.notify()
        if self._error is not None:
            raise self._error

    def _leave(self, party: _Party) -> None:
        with self._lock:
            if party in self._parties:
                self._parties.remove(party)
            self._changed()
            self._advance()

    def _block(self, predicate, deadline: float, what: str) -> bool:
        ident = threading.get_ident()
        with self._lock:
            party = self._threads.get(ident)
        if party is None:  # not a participant: one for this wait
            with self.participant(threading.current_thread().name):
                return self._block(predicate, deadline, what)
        first = True
        while True:
            with self._lock:
                if self._error is not None:
                    raise self._error
                gen = self._gen
            if predicate is not None and predicate():
                return True
            with self._lock:
                if self._t >= deadline:
                    return predicate is None
                if self._gen != gen:
                    continue  # changed while the predicate was checked: again
                if first:  # what it did while running is there for the others to see
                    self._changed()
                    first = False
                party.blocked, party.wake, party.what = True, deadline, what
                party.seen = None if predicate is None else self._gen
                self._advance()
                while party.blocked and (party.seen is None or party.seen >= self._gen):
                    self._wait(party)
                party.blocked, party.what = False, "running"
