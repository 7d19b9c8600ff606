"""The station's live status: one line per vehicle (mode, armed, link, position, slot error)."""

from __future__ import annotations

import sys
import threading

import numpy as np


def status_lines(fleet) -> list[str]:
    """Lines for every vehicle of a :class:`~flocking.gcs.mavlink_fleet.MavlinkFleet`."""
    t = fleet.clock()
    q, _, _, age, ok = fleet._state(t)
    goals = fleet.goals
    lines = [f"t = {t:7.1f} s"]
    for i, h in enumerate(fleet.handles):
        silence = h.silence * fleet.time_scale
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
    seconds, in its own thread, until stopped."""

    def __init__(self, fleet, every: float, stream=None):
        self.fleet = fleet
        self.every = every
        self.stream = stream if stream is not None else sys.stderr
        self._stop = threading.Event()
        self._shown = 0
        self._thread = threading.Thread(target=self._run, name="station status", daemon=True)

    def start(self) -> StatusPrinter:
        """Start the printing thread (not when ``every`` <= 0); returns the printer."""
        if self.every > 0:
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and print the events not shown yet."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.events()

    def events(self) -> None:
        """Print the fleet's link events not shown yet, one line each."""
        for e in self.fleet.events[self._shown :]:
            extra = f" (silent {e.silence:.2f} s)" if e.silence else ""
            print(f"t = {e.t:7.2f} s  vehicle {e.sysid}: {e.what}{extra}", file=self.stream)
        self._shown = len(self.fleet.events)
        self.stream.flush()

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            self.events()
            print("\n".join(status_lines(self.fleet)), file=self.stream, flush=True)
