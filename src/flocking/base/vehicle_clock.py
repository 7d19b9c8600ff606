"""Mission time that keeps pace with the vehicles' own clocks (``station.clock = "vehicles"``).

A simulated autopilot run faster than the wall clock (ArduPilot SITL at ``--speedup K``,
``flocking sitl --time-scale K``) runs *at most* K times the wall clock: on a loaded machine
it falls behind (six ArduCopter SITL instances at ``--speedup 3`` held 1.6-1.9 beside four
busy processes of a higher priority: docs/results/ardupilot-clock.md).
A station on :class:`~flocking.base.clock.WallClock` at K then flies a mission whose time runs
1.6-1.9 times as fast as its vehicles': the guidance's reference agents, the setpoint rate, the
WSN fixes and every timeout are K times the wall clock while the vehicles fly at 1.6-1.9. The
reference agents keep their separation; the vehicles, lagging them, need not.

:class:`VehicleClock` is the wall clock at ``time_scale`` that never runs ahead of any vehicle
it hears by more than ``lead`` mission seconds. Each vehicle's clock (the ``time_boot_ms`` of
its messages, :meth:`VehicleClock.observe`) is put on mission time by the reading it gave when
first heard: ``m_i = r_i - (r_i0 - t_i0)``. With ``f(w)`` the wall clock at ``time_scale``
from the last time the clock was held:

    now(w) = max(previous now, min(f(w), min_i (m_i + lead)))

over the vehicles heard within the last ``stale / time_scale`` wall seconds. So mission time
runs at ``time_scale`` while every vehicle keeps up, at the slowest vehicle's pace when one
does not, is monotonic, and is never held by a vehicle that went silent or whose clock stands
still (a lost vehicle must not stop the clock its loss is timed on). A vehicle whose clock goes
back (a reboot) is put on mission time again. With real vehicles (``time_scale`` 1) their
clocks run at the wall's, and the clock is the wall clock but for a gap of more than ``lead``
in a vehicle's reports.
"""

from __future__ import annotations

import math
import threading
import time
from bisect import bisect_right
from collections.abc import Callable, Hashable

from flocking.base.clock import WallClock

INF = math.inf
#: [s] of wall time between two entries of the mission-to-wall record (:meth:`wall_time_of`)
TRACE_EVERY = 0.02


class _Vehicle:
    __slots__ = ("offset", "remote", "heard")

    def __init__(self, offset: float, remote: float, heard: float):
        self.offset = offset  # remote - mission time at its first reading [s]
        self.remote = remote  # its latest reading [s, its own clock]
        self.heard = heard  # the wall clock's reading when it came [s]


class VehicleClock(WallClock):
    """The wall clock at ``time_scale``, held back to the slowest vehicle heard.

    Parameters
    ----------
    time_scale : float
        Mission seconds per wall second when every vehicle keeps up (the vehicles' nominal
        factor; > 0).
    lead : float, [s] mission
        How far mission time may run ahead of a vehicle's last reading (> 0): its reports'
        period plus their delivery, so that a vehicle keeping up never holds the clock.
    stale : float, [s] mission
        A vehicle not heard for ``stale / time_scale`` wall seconds holds the clock no longer
        (>= lead).
    poll : float, [s] wall
        As :class:`~flocking.base.clock.WallClock`'s.
    source : callable() -> float, [s]
        The wall clock read (``time.monotonic``; another one in tests of the clock).

    Attributes
    ----------
    held : float, [s] mission
        How long the vehicles have held the clock back in all (the wall clock at
        ``time_scale`` since the start, minus mission time).
    """

    def __init__(
        self,
        time_scale: float = 1.0,
        lead: float = 0.5,
        stale: float = 1.0,
        poll: float = 0.01,
        source: Callable[[], float] = time.monotonic,
    ):
        super().__init__(time_scale, poll, source)
        if not (math.isfinite(lead) and lead > 0):
            raise ValueError(f"lead must be finite and > 0, got {lead!r}")
        if not (math.isfinite(stale) and stale >= lead):
            raise ValueError(f"stale must be finite and >= lead ({lead:g}), got {stale!r}")
        self.lead = float(lead)
        self.stale = float(stale)
        self._lock = threading.Lock()
        self._anchor = (0.0, self._wall0)  # (mission time, wall) the free clock runs from
        self._last = 0.0
        self._vehicles: dict[Hashable, _Vehicle] = {}
        self._trace_t = [0.0]  # mission times ...
        self._trace_w = [self._wall0]  # ... and the wall readings they were read at

    #: [s] wall: while the clock is held, mission time may stand still with a deadline a
    #: microsecond away; a wait sleeps at least this long instead of spinning
    min_wait = 0.001

    def __repr__(self) -> str:
        return f"VehicleClock(time_scale={self.time_scale:g}, lead={self.lead:g})"

    @property
    def held(self) -> float:
        """Mission seconds the vehicles have held the clock back (see the class's doc)."""
        with self._lock:
            w = self._source()
            return (w - self._wall0) * self.time_scale - self._now(w)

    def observe(self, key: Hashable, remote: float) -> None:
        """Vehicle ``key``'s clock read ``remote`` [s] (its ``time_boot_ms`` / 1000) in a
        message that has just come (the caller notifies the clock's waiters, as it does for
        every message handled)."""
        remote = float(remote)
        if not math.isfinite(remote):
            return
        with self._lock:
            w = self._source()
            v = self._vehicles.get(key)
            if v is None or remote < v.remote:  # first heard, or rebooted
                self._vehicles[key] = _Vehicle(remote - self._now(w), remote, w)
            elif remote > v.remote:  # a clock that stands still is a silent one
                v.remote, v.heard = remote, w

    def now(self) -> float:
        """Mission time now [s]; see :meth:`Clock.now`."""
        with self._lock:
            return self._now(self._source())

    def wall_time_of(self, t: float) -> float:
        """The wall clock's reading [s] at mission time ``t`` [s] (linear between the readings
        the clock recorded; at ``time_scale`` beyond the last one)."""
        with self._lock:
            k = bisect_right(self._trace_t, t) - 1
            if k < 0:
                return self._trace_w[0] + (t - self._trace_t[0]) / self.time_scale
            if k + 1 < len(self._trace_t):
                t0, t1 = self._trace_t[k], self._trace_t[k + 1]
                w0, w1 = self._trace_w[k], self._trace_w[k + 1]
                return w1 if t1 == t0 else w0 + (w1 - w0) * (t - t0) / (t1 - t0)
            return self._trace_w[k] + (t - self._trace_t[k]) / self.time_scale

    # --- under self._lock ------------------------------------------------------------------
    def _free(self, w: float) -> float:
        t_a, w_a = self._anchor
        return t_a + (w - w_a) * self.time_scale

    def _now(self, w: float) -> float:
        free = self._free(w)
        cap = INF
        for v in self._vehicles.values():
            if (w - v.heard) * self.time_scale <= self.stale:
                cap = min(cap, v.remote - v.offset + self.lead)
        t = max(self._last, min(free, cap))
        if t < free:  # held: the free clock runs on from here
            self._anchor = (t, w)
        self._last = t
        if w - self._trace_w[-1] >= TRACE_EVERY and t > self._trace_t[-1]:
            self._trace_t.append(t)
            self._trace_w.append(w)
        return t


__all__ = ["VehicleClock"]
