"""Faults of a run's own threads: caught where each thread runs, recorded, acted on by the run.

A thread that serves a run (a ground station's setpoint sender, its status printer, its WSN
estimator, the I/O thread of a link; a simulated fleet's physics) must not die with a
traceback while the run goes on as if nothing happened. Its target is wrapped by
:meth:`Faults.guard`, or its own ``except`` hands the exception to :meth:`Faults.record`; the
run's own thread asks :meth:`Faults.check` (or :attr:`Faults.first`) at its next step and ends
the run its way (a station lands every vehicle it still hears), and the command line prints
the :class:`~flocking.base.errors.ThreadFault` as one line, exit code 1.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from flocking.base.errors import ThreadFault


class Faults:
    """The unexpected exceptions of one run's threads, the first one first.

    Parameters
    ----------
    notify : callable() or None
        Called after each fault is recorded (a clock's ``notify``, so that waits re-check).
    now : callable() -> float, or None
        Mission time [s], stamped on each fault (the run may set :attr:`now` later, once its
        mission time starts).
    """

    def __init__(
        self,
        notify: Callable[[], None] | None = None,
        now: Callable[[], float] | None = None,
    ) -> None:
        self._lock = threading.Lock()
        self._faults: list[ThreadFault] = []
        self._notify = notify
        self.now = now
        self._listeners: list[Callable[[ThreadFault], None]] = []

    def record(self, thread: str, error: BaseException, t: float | None = None) -> ThreadFault:
        """Record that ``thread`` stopped on ``error`` (at mission time ``t`` [s] if known).

        Returns the fault; the first one recorded is the one a run reports. Listeners
        (:meth:`on_first`) are called once, for the first.
        """
        if t is None and self.now is not None:
            t = self.now()
        fault = error if isinstance(error, ThreadFault) else ThreadFault(thread, error, t)
        with self._lock:
            self._faults.append(fault)
            first = len(self._faults) == 1
            listeners = list(self._listeners) if first else []
        for fn in listeners:
            fn(fault)
        if self._notify is not None:
            self._notify()
        return fault

    def on_first(self, fn: Callable[[ThreadFault], None]) -> None:
        """Call ``fn(fault)`` (in the faulting thread) when the first fault is recorded; at
        once if there is one already."""
        with self._lock:
            now = self._faults[0] if self._faults else None
            if now is None:
                self._listeners.append(fn)
        if now is not None:
            fn(now)

    @property
    def first(self) -> ThreadFault | None:
        """The first fault recorded, or None."""
        with self._lock:
            return self._faults[0] if self._faults else None

    @property
    def all(self) -> list[ThreadFault]:
        """Every fault recorded, in order."""
        with self._lock:
            return list(self._faults)

    def check(self) -> None:
        """Raise the first fault recorded, if any (in the run's own thread)."""
        fault = self.first
        if fault is not None:
            raise fault

    def guard(self, target: Callable[[], Any], thread: str) -> Callable[[], None]:
        """``target`` for a thread named ``thread``: an exception it raises (not a
        ``SystemExit``) is recorded here instead of escaping the thread."""

        def run() -> None:
            try:
                target()
            except Exception as exc:  # recorded: the run acts on it (see the module doc)
                self.record(thread, exc)

        return run
