"""The live page's feed from the ground station, and the page's commands to it.

The station calls two hooks (:func:`flocking.gcs.station.fly_mission`'s ``observer``):
``flying(fleet, plan, mission)`` once the fleet exists, which returns the fleet the mission
flies (a :class:`MissionFleet` around it: it sees the phases go by and takes the page's Hold
and Land all), and ``stopped()`` at the end. A thread of the feed's own samples the fleet at
the telemetry rate and hands each frame to the server, which never makes it wait: a slow or
closed page loses frames, the setpoint stream is not touched.

The page's commands go through the station's own code paths: Land all raises
``KeyboardInterrupt`` in the mission (what Ctrl-C does: every vehicle lands, the command
exits 130), Hold is :meth:`MavlinkFleet.hold` (and the mission's later setpoints are not
streamed), Land is the vehicle's LAND command. Each is an event of the fleet's log (in
``metrics.json``) and its messages are in the .tlog.
"""

from __future__ import annotations

import _thread
import threading
from types import SimpleNamespace
from typing import Any

import numpy as np

#: Events shown in each frame (the newest).
EVENTS_SHOWN = 200
#: Pseudo system id of the page's own events in the fleet's log.
PAGE = 0


class PhasedFleet:
    """The fleet as the mission sees it: every call goes to ``fleet``; its phases (takeoff,
    formation, hold, landing, landed) are noted on ``feed.phase``."""

    def __init__(self, fleet, feed):
        object.__setattr__(self, "_fleet", fleet)
        object.__setattr__(self, "_feed", feed)

    def __getattr__(self, name: str):
        return getattr(self._fleet, name)

    def __setattr__(self, name: str, value) -> None:
        setattr(self._fleet, name, value)

    def _check(self) -> None:
        """Between the fleet's calls: nothing here (the live page's Land all, below)."""

    def takeoff(self, altitude, timeout: float = 10.0) -> None:
        """The fleet's takeoff (phase ``takeoff``, then ``formation``)."""
        self._feed.phase = "takeoff"
        self._fleet.takeoff(altitude, timeout)
        self._check()
        self._feed.phase = "formation"

    def hold(self) -> None:
        """The fleet's hold (phase ``hold``)."""
        self._feed.phase = "hold"
        self._fleet.hold()

    def land(self, timeout: float = 20.0) -> None:
        """The fleet's landing (phase ``landing``, then ``landed``)."""
        self._feed.phase = "landing"
        self._fleet.land(timeout)
        self._feed.phase = "landed"


class MissionFleet(PhasedFleet):
    """The fleet as a flown mission sees it: the page's Hold drops the mission's later
    setpoints, its Land all raises ``KeyboardInterrupt`` in the mission's next call."""

    def _check(self) -> None:
        self._feed.raise_if_landing()

    def observe(self):
        """The fleet's observation."""
        self._check()
        return self._fleet.observe()

    def command(self, setpoint) -> None:
        """The fleet's command, unless the page said Hold."""
        self._check()
        if not self._feed.held:
            self._fleet.command(setpoint)

    def wait_until(self, t: float) -> None:
        """The fleet's wait."""
        self._check()
        self._fleet.wait_until(t)
        self._check()


class LiveFeed:
    """Frames of a flight for the live page, and the page's commands.

    Attributes
    ----------
    phase : str
        ``preflight``, ``takeoff``, ``formation``, ``hold``, ``landing``, ``landed``.
    held : bool
        The page said Hold.
    frames : int
        Frames handed to the server.
    """

    def __init__(self):
        self.server = None
        self.fleet = None
        self.plan = None
        self.phase = "preflight"
        self.held = False
        self.frames = 0
        self.telemetry_hz = 10.0
        self._land = False
        self._station_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._thread = None
        self._lock = threading.Lock()
        self._publishing = threading.Lock()  # the feed's thread; the station's once joined

    # ---------------------------------------------------------------- the station's hooks
    def attach_server(self, server) -> None:
        """Hand frames to ``server.publish(text)``."""
        self.server = server

    def flying(self, fleet, plan, mission) -> MissionFleet:
        """The station's hook once the fleet exists: start sampling it; the fleet to fly."""
        self.fleet, self.plan = fleet, plan
        self.telemetry_hz = float(mission.station.telemetry_hz)
        self._station_thread = threading.current_thread()
        self._thread = fleet._clock.start_thread(_guarded(fleet, self._run, FEED), FEED)
        return MissionFleet(fleet, self)

    def stopped(self) -> None:
        """The station's hook at the end (also :meth:`close`): stop sampling."""
        self._stop.set()
        if self.fleet is not None and self._thread is not None:
            clock = self.fleet._clock
            clock.notify()
            clock.join(self._thread, clock.now() + clock.from_wall(2.0))
            self._thread = None
            self._publish()  # the last state

    def close(self) -> None:
        """Stop sampling (idempotent)."""
        self.stopped()

    # ---------------------------------------------------------------- frames
    def _run(self) -> None:
        clock = self.fleet._clock
        period = 1.0 / self.telemetry_hz
        nxt = clock.now()
        while not self._stop.is_set():
            self._publish()
            nxt += period
            clock.wait_for(self._stop.is_set, max(nxt, clock.now()))

    def _publish(self) -> None:
        if self.server is None or self.fleet is None:
            return
        from flocking.ui.server import dumps

        with self._publishing:  # (the last frame comes from the station's thread)
            self.server.publish(dumps({"type": "frame", **self.frame()}))
            self.frames += 1

    def frame(self) -> dict[str, Any]:
        """The flight now: phase, vehicles, slots, obstacles, lost spheres, the event log.

        Read only: what the station's handles last heard (the station's own link watch and
        its log are left to the station), numbered ``seq`` in the order handed out."""
        fleet = self.fleet
        t = fleet.clock()
        q, p, ok, silence, lost = reported(fleet)
        goals = fleet.goals
        vehicles = []
        for i, h in enumerate(fleet.handles):
            a = h.latest.get("ATTITUDE")
            yaw = float(fleet.room.yaw_to_room(a.yaw)) if a is not None else None
            slot = goals[i] if goals is not None else None
            err = None
            if slot is not None and np.all(np.isfinite(slot)) and np.all(np.isfinite(q[i])):
                err = float(np.linalg.norm(q[i] - slot))
            vehicles.append({
                "sysid": h.sysid, "q": q[i].tolist(), "p": p[i].tolist(), "yaw": yaw,
                "mode": h.mode, "armed": bool(h.armed), "silence": float(silence[i]),
                "link": "lost" if lost[i] else "ok", "ok": bool(ok[i]),
                "slot": None if slot is None else slot.tolist(), "slot_err": err,
            })  # fmt: skip
        events = [
            {"t": e.t, "sysid": e.sysid, "what": e.what, "silence": e.silence}
            for e in list(fleet.events)[-EVENTS_SHOWN:]
        ]
        obstacles = self.plan.obstacles
        return {
            "seq": self.frames,
            "t": t,
            "phase": self.phase,
            "held": self.held,
            "lost_timeout": fleet.lost_timeout,
            "telemetry_hz": self.telemetry_hz,
            "vehicles": vehicles,
            "spheres": [
                [c.tolist(), float(r)]
                for c, r in zip(obstacles.centers, obstacles.radii, strict=True)
            ],
            "lost_spheres": self._lost_spheres(q, p, lost, silence),
            "events": events,
        }

    def _lost_spheres(self, q, p, lost, silence) -> list:
        """Where each lost vehicle may be by now (the mission's bound, with the reported
        velocity for the last commanded one)."""
        if not lost.any():
            return []
        from flocking.formation.loss_guidance import spheres_of

        obs = SimpleNamespace(q=q, p=p, age=silence)
        s = spheres_of(self.plan, lost, obs, np.zeros_like(q))
        return [
            {"sysid": self.fleet.handles[int(k)].sysid, "c": c.tolist(), "r": float(r)}
            for k, c, r in zip(s.vehicles, s.centers, s.radii, strict=True)
        ]

    def hello(self) -> dict[str, Any]:
        """The live page's session: what is known before the first frame."""
        return {"phase": self.phase, "frame": self.frame() if self.fleet is not None else None}

    # ---------------------------------------------------------------- commands
    def raise_if_landing(self) -> None:
        """In the mission's thread: raise ``KeyboardInterrupt`` once the page said Land all."""
        with self._lock:
            land, self._land = self._land, False
        if land:
            raise KeyboardInterrupt

    def command(self, name: str, sysid: int | None) -> str:
        """Do the page's command ``land_all``, ``hold`` or ``land`` (of ``sysid``); what was
        done, for the log.

        Raises
        ------
        ValueError
            An unknown command or vehicle, or no fleet yet.
        """
        fleet = self.fleet
        if fleet is None:
            raise ValueError(f"{name}: the fleet is not flying yet (phase {self.phase})")
        t = fleet.clock()
        if name == "land_all":
            fleet._event(t, PAGE, "page: Land all (as Ctrl-C: every vehicle lands)")
            with self._lock:
                self._land = True
            if self.phase == "takeoff" and self._station_thread is threading.main_thread():
                _thread.interrupt_main()  # the takeoff waits inside the fleet: Ctrl-C itself
            return "Land all"
        if name == "hold":
            fleet._event(t, PAGE, "page: Hold (every vehicle holds where it is)")
            self.held = True
            fleet.hold()
            self.phase = "hold"
            return "Hold"
        if name == "land":
            handle = next((h for h in fleet.handles if h.sysid == sysid), None)
            if handle is None:
                raise ValueError(f"land: no vehicle {sysid}")
            fleet._event(t, handle.sysid, "page: Land")
            name = f"page land {sysid}"
            fleet._clock.start_thread(_guarded(fleet, lambda: _land_one(fleet, handle), name), name)
            return f"Land vehicle {sysid}"
        raise ValueError(f"unknown command {name!r} (land_all, hold, land)")


def reported(fleet):
    """What the station's handles last heard, without touching the station's state.

    Returns
    -------
    q, p : (n, 3) ndarray, room [m], [m/s]
        LOCAL_POSITION_NED in the room frame (NaN rows: none yet).
    ok : (n,) bool
        Heard within ``lost_timeout``, armed in GUIDED, not declared lost (the station's
        own test, :meth:`MavlinkFleet.observe`).
    silence : (n,) ndarray, [s]
        Mission time since each was last heard.
    lost : (n,) bool
        Declared lost by the station, or silent for more than ``lost_timeout`` (the station
        declares it at its next look).
    """
    n = fleet.n
    q = np.full((n, 3), np.nan)
    p = np.full((n, 3), np.nan)
    ok = np.zeros(n, dtype=bool)
    silence = np.array([float(h.silence) for h in fleet.handles])
    declared = set(fleet.lost)
    lost = np.array([i in declared for i in range(n)]) | (silence > fleet.lost_timeout)
    now = fleet._clock.now()
    for i, h in enumerate(fleet.handles):
        lp = h.latest.get("LOCAL_POSITION_NED")
        if lp is None:
            continue
        room = fleet.rooms[i]  # each vehicle's own local frame (its own EKF origin outdoors)
        q[i] = room.pos_to_room((lp.x, lp.y, lp.z))
        p[i] = room.vec_to_room((lp.vx, lp.vy, lp.vz))
        age = now - h.heard_at.get("LOCAL_POSITION_NED", now)
        ok[i] = not lost[i] and age < fleet.lost_timeout and h.armed and h.mode == "GUIDED"
    return q, p, ok, silence, lost


def _land_one(fleet, handle) -> None:
    try:
        handle.land()
    except (TimeoutError, RuntimeError) as exc:
        fleet._event(fleet.clock(), handle.sysid, f"LAND not confirmed: {exc}")


#: the name of the thread that hands the page its frames
FEED = "ui feed"


def _guarded(fleet, target, name: str):
    """``target`` for a thread of the page named ``name``: with the station's fault record
    (``fleet.faults``), an exception it raises is a fault of the station's (it lands every
    vehicle and ends the flight with one line), as in the station's own threads."""
    faults = getattr(fleet, "faults", None)
    return target if faults is None else faults.guard(target, name)
