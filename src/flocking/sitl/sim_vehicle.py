"""Simulated ArduCopter-compatible vehicles: a batched plant, one autopilot and one MAVLink 2
endpoint (with its own I/O thread) per vehicle, all in one process.

Each vehicle connects to the ground station the way vehicles do: to one shared UDP port
(``udpout:HOST:PORT`` for every vehicle; the station's ``udpin`` sends everything to all of
them, so each vehicle filters on target_system) or to a port each, or as a server
(``udpin:``/``tcpin:``) that the station connects to. A physics thread advances every vehicle
in simulated time on a :class:`~flocking.base.clock.Clock`: ``time_scale`` times faster than
the wall clock, or in lockstep with a station in the same process.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

from flocking.base.clock import Clock, ClockThread, WallClock
from flocking.base.faults import Faults
from flocking.base.moved import renamed
from flocking.mavlink import signing
from flocking.mavlink.endpoint import MavEndpoint
from flocking.mavlink.frames import RoomFrame
from flocking.mavlink.mav import COPTER_MODE_NAMES, mavlink
from flocking.mavlink.wsn_ranges import WsnConfig
from flocking.quad.setpoint import Setpoint
from flocking.quad.vehicle_plant import PointMassPlant, VehiclePlant
from flocking.sitl.autopilot import LAND_DETECT_TIME, CopterAutopilot
from flocking.sitl.param_store import ParamStore
from flocking.sitl.signing_setup import SigningSetup

log = logging.getLogger(__name__)
PHYSICS = "sim physics"  # the physics thread's name


def grid_positions(count: int, spacing: float = 1.5, columns: int = 3) -> np.ndarray:
    """Room positions (count, 3) [m] of vehicles standing on a grid on the ground."""
    i = np.arange(count)
    return np.column_stack([spacing * (i % columns), spacing * (i // columns), np.zeros(count)])


def port_each(url: str, count: int) -> list[str]:
    """``count`` URLs with consecutive ports from ``url`` (``udpout:127.0.0.1:14550`` ->
    14550, 14551, ...)."""
    head, port = url.rsplit(":", 1)
    return [f"{head}:{int(port) + i}" for i in range(count)]


def default_vehicle_plant() -> VehiclePlant:
    """The quadrotor cascade of :mod:`flocking.quad` (Iris); the point-mass stand-in only
    where flocking.quad is not installed."""
    try:
        from flocking.sitl.quad_plant import QuadPlant
    except ImportError:
        return PointMassPlant()
    return QuadPlant()


class SimVehicle(SigningSetup):
    """One simulated vehicle's MAVLink side: its endpoint, its autopilot, its signing
    (:mod:`flocking.sitl.signing_setup`).

    Parameters
    ----------
    fleet : SimFleet
        Provides the simulated time.
    autopilot : CopterAutopilot
    url : str
        Where this vehicle connects (pymavlink spelling).
    key : SecretKey or None
        A fleet key already set up on the vehicle (as if stored from an earlier SETUP_SIGNING).
    """

    def __init__(
        self,
        fleet: SimFleet,
        autopilot: CopterAutopilot,
        url: str,
        key: signing.SecretKey | None = None,
    ):
        self.fleet = fleet
        self.autopilot = autopilot
        self.sysid = autopilot.sysid
        self.endpoint = MavEndpoint(
            url,
            self.sysid,
            autopilot.compid,
            self._on_message,
            name=f"sim vehicle {self.sysid}",
            clock=fleet.clock,
            on_fault=self._on_fault,
        )
        self._init_signing(key)

    def _on_fault(self, thread: str, error: BaseException) -> None:
        """The vehicle's I/O thread stopped on ``error``: nothing reaches it or leaves it any
        more, so it lands (or disarms on the ground) at once, and the fleet records it."""
        self.fleet.faults.record(thread, error, self.fleet.now())
        self.fleet.fault_failsafe([self.fleet.vehicles.index(self)], "its link stopped")

    def _on_message(self, ep: MavEndpoint, msg) -> None:
        if msg.get_type() == "SETUP_SIGNING":
            self._on_setup_signing(msg)
            return
        for reply in self.autopilot.handle(msg, self.fleet.now()):
            ep.send(reply)

    def emit_telemetry(self, now: float) -> None:
        """Queue the telemetry due at simulated time ``now`` (called by the physics loop, so
        rates hold in simulated time; the I/O thread writes it out)."""
        for m in self.autopilot.telemetry(now):
            self.endpoint.post(m)

    @property
    def rejected(self) -> int:
        """Incoming packets dropped by signing or parsing (bad signature, replay, garbage)."""
        return self.endpoint.bad_data


@dataclass(frozen=True)
class FleetSnapshot:
    """Room-frame state of a simulated fleet at one simulated time (for tests and displays).

    Attributes
    ----------
    t : float, [s]
    q : (n, 3) ndarray, room [m]
        Where the vehicles are.
    v : (n, 3) ndarray, room [m/s]
    armed, airborne : (n,) bool ndarray
    mode : tuple of str
    q_nav : (n, 3) ndarray, room [m]
        Where each autopilot believes it is (its EKF: the truth, or the external fixes).
    p, p_nav
        The old names of ``q`` and ``q_nav`` (``p`` is velocity in the engine); they work,
        with a ``DeprecationWarning``, until 0.3.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    armed: np.ndarray
    airborne: np.ndarray
    mode: tuple
    q_nav: np.ndarray | None = None

    p = renamed("q")
    p_nav = renamed("q_nav")


class SimFleet:
    """Several simulated ArduCopters in one process.

    Parameters
    ----------
    urls : str or list of str
        One URL for all vehicles (a shared port) or one per vehicle.
    count : int
    sysids : list of int or None
        System ids (1..count when None).
    positions : (count, 3) array_like or None
        Room positions on the ground [m]; a 1.5 m grid when None.
    plant : VehiclePlant or None
        The vehicle model; :func:`default_vehicle_plant` (the quadrotor cascade) when None.
    time_scale : float
        Simulated seconds per wall-clock second (of the wall clock made when ``clock`` is
        None).
    dt : float, [s]
        Autopilot loop period in simulated time.
    room : RoomFrame
        The room's placement; the vehicles' local NED frame is the room's (its EKF origin).
    origin : (lat, lon, alt) or None
        A configured EKF origin (GPS-like); None means indoors: the station must send
        SET_GPS_GLOBAL_ORIGIN before GUIDED.
    params : dict or None
        Parameter overrides applied to every vehicle (e.g. ``{"FS_GCS_ENABLE": 5}``).
    key : SecretKey or None
        A signing key already stored on the vehicles.
    wsn : WsnConfig or None
        A room WSN: every vehicle sends the ranges its reference nodes measure
        (:mod:`flocking.mavlink.wsn_ranges`), and boots with VISO_TYPE 1 (configured for the
        fixes a station makes of them; VISO_TYPE is read at boot only) unless ``params`` says
        otherwise.
    clock : Clock or None
        The time the physics runs on (its I/O threads too); simulated time ``now()`` is the
        clock's time since :meth:`start`.

    Attributes
    ----------
    faults : Faults
        Unexpected exceptions of the fleet's threads, first first. A vehicle whose I/O thread
        fails lands (or disarms on the ground: :meth:`CopterAutopilot.fault_failsafe`); a
        failed physics step lands every vehicle, and the physics steps on while the steps
        still move time (a fault that stops time stops the physics and the motors with it).
    error : BaseException or None
        The physics thread's first exception.
    video : SimVideo or None
        A camera and a video transmitter on every vehicle (:mod:`flocking.sitl.video`),
        given the true state after every physics step; closed by :meth:`stop`.
    """

    def __init__(
        self,
        urls,
        count: int = 1,
        sysids=None,
        positions=None,
        plant: VehiclePlant | None = None,
        time_scale: float = 1.0,
        dt: float = 0.02,
        room: RoomFrame | None = None,
        origin=None,
        params: dict | None = None,
        key: signing.SecretKey | None = None,
        wsn: WsnConfig | None = None,
        clock: Clock | None = None,
        video=None,
    ):
        self.video = video
        urls = [urls] * count if isinstance(urls, str) else list(urls)
        if len(urls) != count:
            raise ValueError("give one URL for all vehicles or one per vehicle")
        listening = [u for u in urls if u.startswith(("udpin:", "tcpin:"))]
        if len(set(listening)) != len(listening):
            raise ValueError(
                "vehicles cannot share a listening port (udpin:/tcpin:): give one port each "
                "(flocking sitl --port-each), or let them connect out to the station (udpout:)"
            )
        sysids = list(range(1, count + 1)) if sysids is None else list(sysids)
        self.room = room or RoomFrame()
        self.plant = plant if plant is not None else default_vehicle_plant()
        self.clock = clock if clock is not None else WallClock(time_scale)
        self.time_scale = self.clock.time_scale
        self.dt = float(dt)
        q0 = grid_positions(count) if positions is None else np.asarray(positions, float)
        yaw0 = np.zeros(count)
        self.state = self.plant.initial(q0, yaw0)
        self.t = 0.0
        home_ned = self.room.pos_to_ned(q0)
        yaw_ned = self.room.yaw_to_ned(yaw0)
        params = dict(params or {})
        if wsn is not None:
            params.setdefault("VISO_TYPE", 1)
        self.autopilots = [
            CopterAutopilot(
                s, ParamStore.defaults(**params), home_ned[i], origin, float(yaw_ned[i])
            )
            for i, s in enumerate(sysids)
        ]
        if wsn is not None:
            for ap in self.autopilots:
                ap.wsn = wsn.tag(self.room, ap.sysid)
                ap.rates_hz[mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY] = wsn.rate
        self.vehicles = [
            SimVehicle(self, ap, u, key) for ap, u in zip(self.autopilots, urls, strict=True)
        ]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: ClockThread | None = None
        self.error: BaseException | None = None
        self.faults = Faults(self.clock.notify, self.now)
        self.physics_stopped = False
        self._observe()

    def now(self) -> float:
        """Simulated time [s] (advances only as the physics steps)."""
        return self.t

    def start(self) -> SimFleet:
        """Start every vehicle's MAVLink endpoint and the physics thread; returns the fleet."""
        for v in self.vehicles:
            v.endpoint.start()
        self._thread = self.clock.start_thread(self._run, PHYSICS)
        return self

    def stop(self) -> None:
        """Stop the physics thread, then every endpoint."""
        self._stop.set()
        self.clock.notify()
        if self._thread is not None:
            self.clock.join(self._thread, self.clock.now() + self.clock.from_wall(5.0))
        for v in self.vehicles:
            v.endpoint.stop()
        if self.video is not None:
            self.video.close()

    def __enter__(self) -> SimFleet:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run(self) -> None:
        clock = self.clock
        c0 = clock.now()
        t0 = self.t
        try:
            while not self._stop.is_set():
                target = t0 + (clock.now() - c0)
                steps = 0
                while self.t + self.dt <= target + 1e-9 and steps < 50:
                    before = self.t
                    try:
                        self.step()
                    except Exception as exc:  # see the class doc: land, or stop
                        if not self._physics_fault(exc, moved=self.t > before):
                            return
                    steps += 1
                if steps == 50:  # running behind: let the simulated clock slip, not pile up
                    c0 = clock.now()
                    t0 = self.t
                clock.wait_for(self._stop.is_set, c0 + (self.t + self.dt - t0))
        except Exception as exc:  # outside a step (the clock): the physics cannot go on
            if self.error is None:
                self.error = exc
                self.faults.record(PHYSICS, exc, self.t)
            self._motors_off()

    def _physics_fault(self, exc: Exception, moved: bool) -> bool:
        """A physics step raised ``exc``: the first time, every vehicle lands; afterwards the
        physics goes on only while its steps still move time (``moved``). Returns whether the
        physics goes on."""
        first = self.error is None
        if first:
            self.error = exc
            self.faults.record(PHYSICS, exc, self.t)
            self.fault_failsafe(None, "physics fault")
            return True
        if moved:
            return True
        self._motors_off()
        return False

    def _motors_off(self) -> None:
        self.physics_stopped = True
        with self._lock:
            for ap in self.autopilots:
                ap.motors_off(self.t, "physics stopped")
        self.clock.notify()

    def fault_failsafe(self, which=None, why: str = "fault") -> None:
        """Vehicles ``which`` (indices; every one when None) land now, or disarm on the
        ground (:meth:`CopterAutopilot.fault_failsafe`)."""
        rows = range(len(self.autopilots)) if which is None else which
        for i in rows:
            self.autopilots[i].fault_failsafe(self.t, why)
        self.clock.notify()

    def all_disarmed(self) -> bool:
        """Whether no vehicle is armed (landed, or never flown)."""
        return not any(ap.armed for ap in self.autopilots)

    def landing_time(self) -> float:
        """A bound [s, simulated] on the time a LAND takes from now: every vehicle's height
        at its descent speeds (WPNAV_SPEED_DN above 10 m, LAND_SPEED below), the land
        detector's second, and 5 s for the brake and touchdown."""
        bound = 0.0
        for ap in self.autopilots:
            if not ap.armed:
                continue
            h = max(ap.altitude, 0.0)
            fast, slow = ap.params["WPNAV_SPEED_DN"] / 100.0, ap.params["LAND_SPEED"] / 100.0
            bound = max(bound, max(h - 10.0, 0.0) / fast + min(h, 10.0) / slow)
        return bound + LAND_DETECT_TIME + 5.0

    def step(self) -> None:
        """Advance every vehicle by one autopilot period ``dt``."""
        with self._lock:
            t = self.t + self.dt
            outs = [ap.setpoint(t, self.dt) for ap in self.autopilots]
            rest = np.array([o[0] for o in outs])
            if not rest.all():  # all on the ground: nothing moves, the plant is not stepped
                room = self.room
                sp = Setpoint(
                    position=room.pos_to_room(np.array([o[1] for o in outs])),
                    velocity=room.vec_to_room(np.array([o[2] for o in outs])),
                    acceleration=room.vec_to_room(np.array([o[3] for o in outs])),
                    yaw=room.yaw_to_room(np.array([o[4] for o in outs])),
                )
                state = self.plant.advance(self.state, sp, self.dt)
                # the ground: vehicles not flying, and any that reach it, rest on it
                below = self.plant.observe(state).p[:, 2] < 0.0
                self.state = self.plant.rest(state, rest | below)
            self.t = t
            self._observe()
            if self.video is not None:
                obs = self.plant.observe(self.state)
                self.video.tick(t, obs.p, obs.euler)
            for v in self.vehicles:
                v.emit_telemetry(t)

    def _observe(self) -> None:
        obs = self.plant.observe(self.state)
        q = self.room.pos_to_ned(obs.p)  # VehicleReadout.p is the position
        v = self.room.vec_to_ned(obs.v)
        yaw = self.room.yaw_to_ned(obs.euler[:, 2])
        for i, ap in enumerate(self.autopilots):
            euler = np.array([obs.euler[i, 0], obs.euler[i, 1], yaw[i]])
            ap.observe(self.t, q[i], v[i], euler, obs.rates[i])

    def snapshot(self) -> FleetSnapshot:
        """The fleet's room-frame state now (taken under the physics lock)."""
        with self._lock:
            obs = self.plant.observe(self.state)
            return FleetSnapshot(
                t=self.t,
                q=obs.p.copy(),
                v=obs.v.copy(),
                armed=np.array([ap.armed for ap in self.autopilots]),
                airborne=np.array([ap.airborne for ap in self.autopilots]),
                mode=tuple(COPTER_MODE_NAMES.get(ap.mode, str(ap.mode)) for ap in self.autopilots),
                q_nav=self.room.pos_to_room(np.array([ap.q for ap in self.autopilots])),
            )
