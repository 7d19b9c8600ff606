"""The formation mission's :class:`~flocking.formation.fleet.Fleet` over MAVLink: ArduCopter
vehicles (real, or ``flocking sitl``) behind the station's links.

- ``clock()``: mission time since the fleet was made, on the station's
  :class:`~flocking.base.clock.Clock` (a wall clock times ``time_scale`` for real flights), so
  the mission, the setpoint rate and the link-loss timeout share one time base.
- ``observe()``: LOCAL_POSITION_NED of each vehicle in the room frame (one conversion,
  :class:`~flocking.mavlink.frames.RoomFrame`); ``ok`` is False for a vehicle that is lost (silent
  for ``lost_timeout``), has no position, is disarmed or has left GUIDED (its own failsafe).
  With WSN navigation (``positions``), the mission sees the station's WSN estimates instead,
  and the frames keep both (``q``: reported, ``q_est``: estimated).
- ``command()``: the latest targets; a sender thread streams SET_POSITION_TARGET_LOCAL_NED to
  each ``ok`` vehicle at ``setpoint_hz`` (mission time), with the type_mask of the fields given.
- ``takeoff``: GUIDED, arm, MAV_CMD_NAV_TAKEOFF, wait for the altitude +- 5 cm and for a
  heartbeat saying armed in GUIDED; ``hold``: a
  position-only target where each vehicle is; ``land``: LAND mode, wait for every reachable
  vehicle to disarm.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.base.clock import Clock, WallClock, run_parallel
from flocking.base.errors import warn
from flocking.base.faults import Faults
from flocking.formation.fleet import FleetError, Observation
from flocking.gcs.vehicle_handle import CommandRefused, CommandTimeout, VehicleHandle
from flocking.mavlink.frames import RoomFrame
from flocking.mavlink.mav import (
    COPTER_MODES,
    MASK_ACC,
    MASK_POS,
    MASK_VEL,
    MASK_YAW,
    MASK_YAW_RATE,
    mavlink,
)
from flocking.quad import rotation
from flocking.quad.setpoint import Setpoint

FloatArray = NDArray[np.float64]
M = mavlink
TAKEOFF_TOLERANCE = 0.05  # [m]
SENDER = "station setpoints"  # the sender thread's name


def type_mask(position: bool, velocity: bool, acceleration: bool, yaw: bool) -> int:
    """SET_POSITION_TARGET_LOCAL_NED type_mask (bit set = ignored) for the fields used; yaw
    rate is always ignored. Position only: 3576; position + velocity: 3520."""
    mask = MASK_YAW_RATE
    if not position:
        mask |= MASK_POS
    if not velocity:
        mask |= MASK_VEL
    if not acceleration:
        mask |= MASK_ACC
    if not yaw:
        mask |= MASK_YAW
    return mask


#: how long [s wall] the reason for a refused arming may trail its COMMAND_ACK
REFUSAL_TEXT_WAIT = 1.0
#: ArduPilot's STATUSTEXT prefixes for why it will not arm
REFUSAL_PREFIXES = ("PreArm:", "Arm:")


def arming_refusal(h: VehicleHandle, since: float) -> str | None:
    """The vehicle's own reason for refusing to arm (its newest "PreArm: ..." or "Arm: ..."
    STATUSTEXT after mission time ``since``), or None when it gave none."""
    found: list[str] = []

    def got(h):
        text = h.text_since(since, REFUSAL_PREFIXES)
        if text is not None:
            found.append(text)
        return text is not None

    h.wait(got, 0.0) or h.wait(got, h.clock.from_wall(REFUSAL_TEXT_WAIT))
    return found[-1] if found else None


#: attempts to arm a vehicle whose pre-arm checks failed a moment and pass again
ARM_ATTEMPTS = 3
#: how long [s wall] a refused vehicle's pre-arm checks are given to pass again
PREARM_RECOVERY_WAIT = 2.0


def prearm_passes_again(h: VehicleHandle, since: float) -> bool:
    """Whether the vehicle reports its pre-arm checks passing (SYS_STATUS health bit
    MAV_SYS_STATUS_PREARM_CHECK) in a SYS_STATUS heard after mission time ``since``, within
    :data:`PREARM_RECOVERY_WAIT` wall seconds: a refusal that was a moment's (indoors, a
    visual-odometry fix that came late: "PreArm: VisOdom: not healthy"). False for a vehicle
    that does not report the bit."""

    def passing(h) -> bool:
        return h.heard_at.get("SYS_STATUS", -float("inf")) > since and bool(h.prearm_passing)

    return bool(h.wait(passing, h.clock.from_wall(PREARM_RECOVERY_WAIT)))


def _row(a: np.ndarray | None, i: int) -> np.ndarray | None:
    if a is None:
        return None
    r = np.asarray(a[i], dtype=float)
    return r if np.all(np.isfinite(r)) else None


def attitude_quaternion(roll, pitch, yaw_room) -> FloatArray:
    """Room-frame quaternions (n, 4) from ArduPilot's roll, pitch (FRD body, [rad]) and the
    room heading [rad]: ``q = yaw(z) * pitch(y, -pitch) * roll(x, roll)`` (FLU body)."""
    roll, pitch, yaw_room = (
        np.atleast_1d(np.asarray(a, dtype=float)) for a in (roll, pitch, yaw_room)
    )
    n = roll.shape[0]
    ex = np.broadcast_to([1.0, 0.0, 0.0], (n, 3))
    ey = np.broadcast_to([0.0, 1.0, 0.0], (n, 3))
    q = rotation.multiply(rotation.from_axis_angle(ey, -pitch), rotation.from_axis_angle(ex, roll))
    return rotation.multiply(rotation.from_yaw(yaw_room), q)


@dataclass
class FlightFrames:
    """What the station heard, one frame per observation (room frame)."""

    t: list[float] = field(default_factory=list)
    q: list[FloatArray] = field(default_factory=list)
    p: list[FloatArray] = field(default_factory=list)
    att: list[FloatArray] = field(default_factory=list)
    ok: list[NDArray[np.bool_]] = field(default_factory=list)
    q_est: list[FloatArray] = field(default_factory=list)  # WSN estimates, when used

    def arrays(self) -> dict[str, np.ndarray]:
        """Each list stacked into an array, frame axis first.

        ``t`` (T,) [s], ``q`` (T, n, 3) [m], ``p`` (T, n, 3) [m/s], ``att`` (T, n, 4)
        quaternions, ``ok`` (T, n) bool, ``q_est`` (T, n, 3) [m] (empty without WSN estimates).
        """
        return {k: np.array(v) for k, v in vars(self).items()}


@dataclass(frozen=True)
class LinkEvent:
    """``t`` [s] mission time, vehicle ``sysid``, ``what`` happened; ``silence`` [s] mission
    time since the vehicle was last heard (for losses)."""

    t: float
    sysid: int
    what: str
    silence: float = 0.0


class MavlinkFleet:
    """n ArduCopters the formation mission flies over MAVLink.

    Parameters
    ----------
    handles : list of VehicleHandle
        In the mission's vehicle order.
    room : RoomFrame, or a list of them (one per vehicle)
        Each vehicle's local NED frame relative to the room: one for all when they share an
        EKF origin (indoors, the station's), one each when every vehicle set its own (GPS,
        :func:`~flocking.mavlink.frames.room_frames`).
    clock : Clock or float
        Mission time (the handles' clock); a number is a wall clock's time scale (mission
        seconds per wall second).
    setpoint_hz : float, [Hz]
        Setpoint stream per vehicle, mission time.
    lost_timeout : float, [s]
        Silence (mission time) after which a vehicle is lost.
    on_assign : callable(q0, t0) -> (n, 3) goals, or None
        Called on the first observation after takeoff (the one the mission assigns from) to
        learn each vehicle's slot for the status display.
    positions : WsnNavigator or None
        Where the mission's positions come from instead of LOCAL_POSITION_NED:
        ``positions.estimates()`` -> room positions (n, 3) [m] and ages (n,) [s].
    faults : Faults or None
        The station's: the sender thread records its unexpected exception there (instead of
        dying with it), and the mission's next :meth:`observe` or :meth:`wait_until` raises
        the first fault any station thread recorded
        (:class:`~flocking.base.errors.ThreadFault`); :meth:`land` never does.
    """

    def __init__(
        self,
        handles: list[VehicleHandle],
        room: RoomFrame | list[RoomFrame],
        clock: Clock | float = 1.0,
        setpoint_hz: float = 10.0,
        lost_timeout: float = 3.0,
        on_assign: Callable | None = None,
        positions=None,
        faults: Faults | None = None,
    ):
        self.handles = list(handles)
        self.faults = faults
        self.positions = positions
        self.takeoff_tolerance = TAKEOFF_TOLERANCE  # [m]
        self.rooms = list(room) if isinstance(room, list | tuple) else [room] * len(handles)
        if len(self.rooms) != len(handles):
            raise ValueError(f"{len(self.rooms)} room frames for {len(handles)} vehicles")
        self.room = self.rooms[0]
        if not hasattr(clock, "now"):
            clock = WallClock(float(clock))
        self._clock = clock
        self.time_scale = clock.time_scale
        self.setpoint_hz = float(setpoint_hz)
        self.lost_timeout = float(lost_timeout)
        self.on_assign = on_assign
        self._t0 = clock.now()
        self._lock = threading.RLock()
        self.frames = FlightFrames()
        self.events: list[LinkEvent] = []
        self.lost: dict[int, float] = {}  # vehicle index -> mission time declared lost
        self._modes: list[str | None] = [None] * self.n
        self.goals: FloatArray | None = None
        self._await_assignment = False
        self.target: Setpoint | None = None  # what the sender streams (room frame)
        self.sent = np.zeros(self.n, dtype=int)
        self.send_times: list[float] = []
        self._stop = threading.Event()
        stream = self._stream if faults is None else faults.guard(self._stream, SENDER)
        self._sender = clock.start_thread(stream, SENDER)

    # ------------------------------------------------------------------ Fleet protocol
    @property
    def n(self) -> int:
        """Number of vehicles n."""
        return len(self.handles)

    def clock(self) -> float:
        """Mission time now [s]: the clock's time since the fleet was made."""
        return self._clock.now() - self._t0

    def clock_time_of(self, t: float) -> float:
        """The station clock's reading [s] at mission time ``t``."""
        return self._t0 + t

    def wall_of(self, t: float) -> float:
        """The wall clock's reading (``time.monotonic``) [s] at mission time ``t``, for a
        fleet on a :class:`~flocking.base.clock.WallClock` (real vehicles, ArduPilot SITL)."""
        wall_time_of = getattr(self._clock, "wall_time_of", None)
        if wall_time_of is None:
            raise TypeError(f"{self._clock!r} is not a wall clock: it has no wall time")
        return wall_time_of(self.clock_time_of(t))

    def observe(self) -> Observation:
        """The vehicles now, room frame: positions (n, 3) [m] (the WSN estimates when ``positions``
        is given), velocities (n, 3) [m/s], ages (n,) [s] and ``ok`` (heard, armed in GUIDED, not
        lost). Recorded in :attr:`frames`; the first observation with every vehicle ok after takeoff
        calls ``on_assign``. Raises the first fault of a station thread (``faults``).
        """
        self._check_faults()
        t = self.clock()
        q, p, att, age, ok = self._state(t)
        seen = q
        if self.positions is not None:
            seen, age = self.positions.estimates()
            ok = ok & np.all(np.isfinite(seen), axis=1)
        with self._lock:
            self.frames.t.append(t)
            self.frames.q.append(q)
            self.frames.p.append(p)
            self.frames.att.append(att)
            self.frames.ok.append(ok)
            if self.positions is not None:
                self.frames.q_est.append(seen)
            if self._await_assignment and self.on_assign is not None and ok.all():
                self._await_assignment = False
                self.goals = np.asarray(self.on_assign(seen, t), dtype=float)
        return Observation(t, seen, p, age, ok)

    def command(self, setpoint: Setpoint) -> None:
        """Stream ``setpoint`` from now on (held until the next command).

        Parameters
        ----------
        setpoint : Setpoint
            Room-frame targets, rows in the mission's vehicle order: positions (n, 3) [m],
            velocities [m/s], accelerations [m/s^2], yaw (n,) [rad]; only the ``ok`` vehicles
            are sent theirs.
        """
        with self._lock:
            self.target = setpoint

    def wait_until(self, t: float) -> None:
        """Sleep until mission time ``t`` [s], on the fleet's clock; then raise the first fault
        of a station thread (``faults``), if any."""
        self._clock.sleep_until(self._t0 + t)
        self._check_faults()

    def _check_faults(self) -> None:
        if self.faults is not None:
            self.faults.check()

    def takeoff(self, altitude: FloatArray, timeout: float) -> None:
        """Set GUIDED, arm and take off every vehicle at once.

        A vehicle already flying in GUIDED is sent to its altitude instead. Returns when all are
        within ``takeoff_tolerance`` of it, armed in GUIDED.

        Parameters
        ----------
        altitude : float or (n,) ndarray, room [m]
        timeout : float, [s]
            Mission time.

        Raises
        ------
        FleetError
            A command refused or unanswered, a vehicle lost, or not all ready after ``timeout``.
        """
        alt = np.broadcast_to(np.asarray(altitude, dtype=float), (self.n,))
        with self._lock:
            self.target = None

        def climb(i: int) -> None:
            h = self.handles[i]
            try:
                if h.armed and h.in_air and h.mode == "GUIDED":
                    q = self._state(self.clock())[0][i]
                    self._send_target(i, Setpoint(position=[[q[0], q[1], alt[i]]]), 0)
                    return
                h.set_mode("GUIDED")
                for attempt in range(1, ARM_ATTEMPTS + 1):
                    asked = h.clock.now()
                    try:
                        h.arm()
                        break
                    except CommandRefused as exc:
                        why = arming_refusal(h, asked)
                        if attempt == ARM_ATTEMPTS or not prearm_passes_again(h, h.clock.now()):
                            raise FleetError(
                                f"takeoff: vehicle {h.sysid} refused to arm: {why or exc}"
                            ) from None
                        warn(f"vehicle {h.sysid} refused to arm ({why or exc}); arming again")
                h.takeoff(float(alt[i]))
            except (CommandRefused, CommandTimeout) as exc:
                raise FleetError(f"takeoff: vehicle {h.sysid}: {exc}") from None

        # every vehicle at once: on a lossy link the retries of six would add up
        run_parallel(self._clock, [lambda i=i: climb(i) for i in range(self.n)], "takeoff")
        start = self.clock()
        while True:
            q, _, _, _, _ = self._state(self.clock())
            # at the altitude, and the heartbeat says armed in GUIDED (it may lag the ACKs by
            # a heartbeat period, or more on a lossy link: the mission would find them not ok)
            ready = (np.abs(q[:, 2] - alt) < self.takeoff_tolerance) & np.array(
                [h.armed and h.mode == "GUIDED" for h in self.handles]
            )
            if ready.all():
                break
            if self.lost:
                ids = sorted(self.handles[k].sysid for k in self.lost)
                raise FleetError(f"takeoff: vehicles {ids} lost")
            if self.clock() - start > timeout:
                far = np.flatnonzero(~ready)
                ids = [self.handles[k].sysid for k in far]
                raise FleetError(
                    f"takeoff: vehicles {ids} not at altitude, armed in GUIDED after {timeout:g} s"
                )
            self.wait_until(self.clock() + self._clock.from_wall(0.05))
        with self._lock:
            self._await_assignment = True

    def show_goals(self, goals: FloatArray) -> None:
        """Keep each vehicle's goal for the status display; nothing is flown from it.

        Parameters
        ----------
        goals : (n, 3) array_like, room [m]
            NaN rows: in no formation.
        """
        with self._lock:
            self.goals = np.array(goals, dtype=float)

    def hold(self) -> None:
        """Hold every ok vehicle where it is: a position-only target, sent now, then streamed."""
        q, _, _, _, ok = self._state(self.clock())
        hold = Setpoint(position=q)
        with self._lock:
            self.target = hold
        for i in np.flatnonzero(ok):
            self._send_target(int(i), hold, int(i))

    def land(self, timeout: float) -> None:
        """Stop the stream and land every vehicle (LAND mode), then wait until all are disarmed.

        Lost vehicles are sent LAND once without waiting for an answer; the others are commanded all
        at once, so one silent vehicle's retries do not hold back the rest. A vehicle whose link
        no longer runs (its I/O thread stopped on a fault) cannot be told anything: it is left
        to its own GCS failsafe (an event says so) and not waited for. Never raises a station
        thread's fault: this is also how the station ends a mission after one.

        Raises
        ------
        FleetError
            Vehicles still armed after ``timeout`` [s, mission time].
        """
        with self._lock:
            self.target = None
        dead = [not getattr(h.link, "alive", True) for h in self.handles]
        lost = [i in self.lost or dead[i] for i in range(self.n)]
        for i in np.flatnonzero(dead):
            self._event(self.clock(), self.handles[i].sysid, "LAND not sent: its link stopped")
        for i in np.flatnonzero(np.array(lost) & ~np.array(dead)):  # no answer expected
            h = self.handles[i]
            h.send(
                M.MAVLink_command_long_message(
                    h.sysid, h.compid, M.MAV_CMD_DO_SET_MODE,
                    0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES["LAND"], 0, 0, 0, 0, 0,
                )
            )  # fmt: skip

        def land_one(h: VehicleHandle) -> None:
            try:
                h.land()
            except (CommandRefused, CommandTimeout) as exc:
                self._event(self.clock(), h.sysid, f"LAND not confirmed: {exc}")

        # all at once: one silent vehicle's retries must not hold back the others' landing
        reachable = [self.handles[i] for i in np.flatnonzero(~np.array(lost))]
        if reachable:
            run_parallel(self._clock, [lambda h=h: land_one(h) for h in reachable], "land")
        start = self.clock()
        while True:
            self.poll()
            waited = [h for i, h in enumerate(self.handles) if i not in self.lost and not dead[i]]
            if not any(h.armed for h in waited):
                return
            if self.clock() - start > timeout:
                up = [h.sysid for h in self.handles if h.armed]
                raise FleetError(f"land: vehicles {up} still armed after {timeout:g} s")
            self._clock.sleep_until(self._clock.now() + self._clock.from_wall(0.05))

    # ------------------------------------------------------------------ the station's side
    def stop(self) -> None:
        """Stop the setpoint stream (the links are the station's to stop)."""
        self._stop.set()
        self._clock.notify()
        self._clock.join(self._sender, self._clock.now() + self._clock.from_wall(2.0))

    def poll(self) -> None:
        """Update link-loss and mode events (also done by every observation)."""
        self._state(self.clock())

    def _event(self, t: float, sysid: int, what: str, silence: float = 0.0) -> None:
        with self._lock:
            self.events.append(LinkEvent(t, sysid, what, silence))

    def _state(self, t: float):
        n = self.n
        q = np.full((n, 3), np.nan)
        p = np.full((n, 3), np.nan)
        att = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        age = np.full(n, np.inf)
        ok = np.zeros(n, dtype=bool)
        now = self._clock.now()
        for i, h in enumerate(self.handles):
            silence = h.silence
            self._track_link(i, h, t, silence)
            lp = h.latest.get("LOCAL_POSITION_NED")
            if lp is not None:
                q[i] = self.rooms[i].pos_to_room((lp.x, lp.y, lp.z))
                p[i] = self.rooms[i].vec_to_room((lp.vx, lp.vy, lp.vz))
                age[i] = now - h.heard_at.get("LOCAL_POSITION_NED", now)
            a = h.latest.get("ATTITUDE")
            if a is not None:
                att[i] = attitude_quaternion(a.roll, a.pitch, self.rooms[i].yaw_to_room(a.yaw))[0]
            ok[i] = (
                lp is not None
                and i not in self.lost
                and age[i] < self.lost_timeout
                and h.armed
                and h.mode == "GUIDED"
            )
        return q, p, att, age, ok

    def _track_link(self, i: int, h: VehicleHandle, t: float, silence: float) -> None:
        with self._lock:
            if silence > self.lost_timeout and i not in self.lost:
                self.lost[i] = t
                self.events.append(LinkEvent(t, h.sysid, "lost", silence))
            elif silence <= self.lost_timeout and i in self.lost:
                del self.lost[i]
                self.events.append(LinkEvent(t, h.sysid, "link back"))
            mode = h.mode
            if mode != self._modes[i] and mode is not None:
                if self._modes[i] is not None:
                    self.events.append(LinkEvent(t, h.sysid, f"mode {self._modes[i]} -> {mode}"))
                self._modes[i] = mode

    def _send_target(self, i: int, sp: Setpoint, row: int) -> bool:
        pos, vel, acc = _row(sp.position, row), _row(sp.velocity, row), _row(sp.acceleration, row)
        yaw = None if sp.yaw is None or not np.isfinite(sp.yaw[row]) else float(sp.yaw[row])
        if pos is None and vel is None and acc is None:
            return False
        mask = type_mask(pos is not None, vel is not None, acc is not None, yaw is not None)
        zero = np.zeros(3)
        room = self.rooms[i]
        q_ned = room.pos_to_ned(pos) if pos is not None else zero
        v_ned = room.vec_to_ned(vel) if vel is not None else zero
        a_ned = room.vec_to_ned(acc) if acc is not None else zero
        yaw_ned = float(room.yaw_to_ned(yaw)) if yaw is not None else 0.0
        h = self.handles[i]
        h.send(
            M.MAVLink_set_position_target_local_ned_message(
                int(self.clock() * 1000) & 0xFFFFFFFF, h.sysid, h.compid, M.MAV_FRAME_LOCAL_NED,
                mask, *map(float, q_ned), *map(float, v_ned), *map(float, a_ned), yaw_ned, 0.0,
            )
        )  # fmt: skip
        self.sent[i] += 1
        return True

    def _stream(self) -> None:
        period = 1.0 / self.setpoint_hz
        nxt = self.clock()
        while not self._stop.is_set():
            if self._clock.now() < self._t0 + nxt:  # (on the clock's own reading: no rounding)
                self._clock.wait_for(self._stop.is_set, self._t0 + nxt)
                continue
            now = self.clock()
            with self._lock:
                target = self.target
            _, _, _, _, ok = self._state(now)  # also watches the links between observations
            if target is not None:
                for i in np.flatnonzero(ok):
                    self._send_target(int(i), target, int(i))
                self.send_times.append(now)
            nxt += period
            if nxt < now - period:  # fell behind (a stalled machine): do not burst
                nxt = now + period
