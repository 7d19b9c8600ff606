"""The station's live status: one line per vehicle (mode, armed, link, position, slot error)."""

from __future__ import annotations

import sys
import threading

import numpy as np

from flocking.base.clock import Clock, ClockThread, WallClock


def status_lines(fleet) -> list[str]:
    """Lines for every vehicle of a :class:`~flocking.gcs.mavlink_fleet.MavlinkFleet`."""
    t = fleet.clock()
    q, _, _, age, ok = fleet._state(t)
    goals = fleet.goals
    lines = [f"t = {t:7.1f} s"]
    for i, h in enumerate(fleet.handles):
        silence = h.silence
        link = "LOST" if i in fleet.lost else "ok"
        x, y, z = q[i]
        err = "  slot err   -   "
        if goals is not None and np.all(np.isfinite(q[i])) and np.all(np.isfinite(goals[i])):
            err = f"  slot err {np.linalg.norm(q[i] - goals[i]):5.2f} m"
        lines.append(
            f"  sysid {h.sysid:3d}  {h.mode or '?':9s} {'ARMED   ' if h.armed else 'disarmed'}"
            f"  link {link:4s} {silence:5.1f} s  x {x:6.2f} y {y:6.2f} z {z:5.2f} m{err}"
            f"{'' if ok[i] else '  (not flying the mission)'}"
        )
    return lines


class StatusPrinter:
    """Prints :func:`status_lines` and new link events on ``stream`` every ``every`` wall
    seconds (``clock.from_wall(every)`` of mission time), in its own thread, until stopped.

    Parameters
    ----------
    fleet : MavlinkFleet
    every : float, [s] wall
    stream : file or None
        stderr when None.
    clock : Clock or None
        The fleet's (a wall clock at the fleet's time scale when None).
    faults : Faults or None
        Where the printing thread records an unexpected exception (instead of dying with it);
        the station acts on it.
    """

    THREAD = "station status"

    def __init__(self, fleet, every: float, stream=None, clock: Clock | None = None, faults=None):
        self.fleet = fleet
        self.every = every
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock if clock is not None else WallClock(fleet.time_scale)
        self._stop = threading.Event()
        self._shown = 0
        self._thread: ClockThread | None = None
        self.faults = faults

    def start(self) -> StatusPrinter:
        """Start the printing thread (not when ``every`` <= 0); returns the printer."""
        if self.every > 0:
            run = self._run if self.faults is None else self.faults.guard(self._run, self.THREAD)
            self._thread = self.clock.start_thread(run, self.THREAD)
        return self

    def stop(self) -> None:
        """Stop the thread and print the events not shown yet."""
        self._stop.set()
        self.clock.notify()
        if self._thread is not None:
            self.clock.join(self._thread, self.clock.now() + self.clock.from_wall(2.0))
        if self.faults is None:
            self.events()
            return
        try:
            self.events()
        except Exception as exc:  # recorded: the station reports it
            self.faults.record(self.THREAD, exc)

    def events(self) -> None:
        """Print the fleet's link events not shown yet, one line each."""
        for e in self.fleet.events[self._shown :]:
            extra = f" (silent {e.silence:.2f} s)" if e.silence else ""
            print(f"t = {e.t:7.2f} s  vehicle {e.sysid}: {e.what}{extra}", file=self.stream)
        self._shown = len(self.fleet.events)
        self.stream.flush()

    def _run(self) -> None:
        period = self.clock.from_wall(self.every)
        while not self.clock.wait_for(self._stop.is_set, self.clock.now() + period):
            self.events()
            print("\n".join(status_lines(self.fleet)), file=self.stream, flush=True)
