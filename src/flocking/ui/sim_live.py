"""The live page of a simulated formation (``flocking formation ... --ui``).

The formation simulator runs in simulated time (:class:`flocking.formation.model_fleet.ModelFleet`).
The feed wraps the fleet's ``wait_until``: every ``1 / rate`` simulated seconds it hands the
server a frame of the same shape as a flight's (:mod:`flocking.ui.live`), and with ``speed``
it paces the simulation to that many simulated seconds per wall second so that it can be
watched. It only reads the simulation (no random draws, nothing commanded): the run is the
same with or without the page. A simulation takes no commands: the page hides them, and a
command request is refused.
"""

from __future__ import annotations

import math
import threading
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from flocking.quad import rotation
from flocking.ui.live import EVENTS_SHOWN, PhasedFleet

#: Frames per simulated second (the page's rate; the flights' telemetry rate).
RATE = 10.0


class SimFeed:
    """Frames of a simulated formation for the live page.

    Parameters
    ----------
    speed : float or None
        Simulated seconds per wall second (None or ``inf``: as fast as it runs).
    rate : float, [Hz]
        Frames per simulated second.

    Attributes
    ----------
    phase : str
        ``preflight``, ``takeoff``, ``formation``, ``hold``, ``landing``, ``landed``, ``ended``.
    frames : int
        Frames handed to the server.
    """

    def __init__(self, speed: float | None = 1.0, rate: float = RATE):
        self.server = None
        self.fleet = None
        self.plan = None
        self.phase = "preflight"
        self.frames = 0
        self.speed = math.inf if speed is None else float(speed)
        self.rate = float(rate)
        self._events: list[dict[str, Any]] = []
        self._lost_seen = None
        self._next = self._t0 = 0.0
        self._wall0 = time.monotonic()
        self._lock = threading.Lock()

    def attach_server(self, server) -> None:
        """Hand frames to ``server.publish(text)``."""
        self.server = server

    # ---------------------------------------------------------------- the simulation's hooks
    def flying(self, fleet, plan) -> PhasedFleet:
        """:func:`~flocking.formation.run.run_formation`'s hook: watch ``fleet``; the fleet to
        fly."""
        self.fleet, self.plan = fleet, plan
        self._lost_seen = np.zeros(fleet.n, dtype=bool)
        self._next = self._t0 = fleet.clock()
        self._wall0 = time.monotonic()
        advance = fleet.wait_until  # the fleet's own method (its takeoff and land call it too)

        def wait_until(t: float) -> None:
            while self._next <= t:
                advance(self._next)
                self._publish()
                self._pace(self._next)
                self._next += 1.0 / self.rate
            advance(t)

        fleet.wait_until = wait_until
        self._publish()
        return PhasedFleet(fleet, self)

    def stopped(self) -> None:
        """The end of the simulation (phase ``ended`` unless it landed): the last frame."""
        if self.fleet is not None:
            if self.phase != "landed":
                self.phase = "ended"
            self._publish()

    def close(self) -> None:
        """Nothing runs of the feed's own (idempotent)."""

    def _pace(self, t: float) -> None:
        if not math.isfinite(self.speed):
            return
        ahead = (t - self._t0) / self.speed - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    # ---------------------------------------------------------------- frames
    def _publish(self) -> None:
        if self.server is None or self.fleet is None:
            return
        from flocking.ui.server import dumps

        with self._lock:
            lost = np.array(self.fleet.lost, dtype=bool)
            t = float(self.fleet.state.t)
            for i in np.flatnonzero(lost & ~self._lost_seen):
                self._events.append({"t": t, "sysid": int(i) + 1, "what": "lost", "silence": 0.0})
            self._lost_seen = lost
            self.server.publish(dumps({"type": "frame", **self.frame()}))
            self.frames += 1

    def frame(self) -> dict[str, Any]:
        """The simulated formation now: the same fields as a flight's frame."""
        fleet = self.fleet
        st = fleet.state
        t = float(st.t)
        q, p = np.array(st.q, dtype=float), np.array(st.p, dtype=float)
        lost = np.array(fleet.lost, dtype=bool)
        silence = np.zeros(fleet.n)
        for i, (t_seen, _, _) in fleet._last_seen.items():
            silence[i] = t - t_seen
        yaw = rotation.yaw_of(np.asarray(st.att, dtype=float))
        goals = fleet.goals
        vehicles = []
        for i in range(fleet.n):
            slot = goals[i] if goals is not None else None
            err = None
            if slot is not None and np.all(np.isfinite(slot)):
                err = float(np.linalg.norm(q[i] - slot))
            vehicles.append({
                "sysid": i + 1, "q": q[i].tolist(), "p": p[i].tolist(),
                "yaw": float(yaw[i]),
                "mode": "simulated", "armed": True, "silence": float(silence[i]),
                "link": "lost" if lost[i] else "ok", "ok": not bool(lost[i]),
                "slot": None if slot is None else slot.tolist(), "slot_err": err,
            })  # fmt: skip
        obstacles = self.plan.obstacles
        return {
            "seq": self.frames,
            "t": t,
            "phase": self.phase,
            "held": False,
            "simulated": True,
            "lost_timeout": None,
            "telemetry_hz": self.rate,
            "vehicles": vehicles,
            "spheres": [
                [c.tolist(), float(r)]
                for c, r in zip(obstacles.centers, obstacles.radii, strict=True)
            ],
            "lost_spheres": self._lost_spheres(lost, t),
            "events": self._events[-EVENTS_SHOWN:],
        }

    def _lost_spheres(self, lost, t: float) -> list:
        if not lost.any():
            return []
        from flocking.formation.loss_guidance import spheres_of

        n = self.fleet.n
        q, p, age = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
        for i, (t_seen, q_seen, p_seen) in self.fleet._last_seen.items():
            q[i], p[i], age[i] = q_seen, p_seen, t - t_seen
        s = spheres_of(self.plan, lost, SimpleNamespace(q=q, p=p, age=age), np.zeros_like(q))
        return [
            {"sysid": int(k) + 1, "c": c.tolist(), "r": float(r)}
            for k, c, r in zip(s.vehicles, s.centers, s.radii, strict=True)
        ]

    def hello(self) -> dict[str, Any]:
        """The live page's session: what is known before the first frame."""
        frame = self.frame() if self.fleet is not None else None
        return {"phase": self.phase, "commands": False, "frame": frame}

    def command(self, name: str, sysid: int | None) -> str:
        """A simulation takes no commands.

        Raises
        ------
        ValueError
            Always.
        """
        raise ValueError(f"{name}: a simulated formation takes no commands")
