"""Simulated vehicles for the formation mission: quadrotors under their cascade, on a simulated
clock, with WSN positions in the loop, and a truthful record of the flight.

The mission only sees :meth:`ModelFleet.observe`: WSN estimates of the positions when a
:class:`~flocking.formation.localizer.Localizer` is given, and the velocities the vehicles'
own estimators report (the true velocity plus ``velocity_noise``). The vehicles fly on their
estimate too: a position target ``x`` handed to a vehicle whose estimate is off by ``e`` brings
its true position to ``x - e`` (the cascade of :mod:`flocking.quad` reads the true state, so the
target is shifted by ``-e`` before it is handed over; the vehicle holds each fix until the next,
with no estimator propagating between them). The metrics are computed on the truth, which
:class:`FlightRecord` keeps at ``monitor_hz``, together with the estimates.

Lost vehicles (``losses``: vehicle index and simulated time): from that time on the vehicle's
radio is dead both ways. The mission sees it as a MAVLink station would after declaring it lost:
``ok`` False, its last position and velocity, ``age`` growing from the loss (the simulation
declares the loss at once; a station needs its ``lost_timeout`` of silence, by which time the
vehicle's sphere has grown by up to that long at full speed). The vehicle itself hears no more
commands: it drops its velocity and acceleration targets and holds its last position target
(an autopilot braking to its last target, as ArduCopter does once GUID_TIMEOUT has passed), until
:meth:`ModelFleet.land` lands every vehicle at the end (its own failsafe would have landed it by
then; ArduCopter with FS_GCS_ENABLE = 5 lands it FS_GCS_TIMEOUT after the link died).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.formation.fleet import FleetError, Observation
from flocking.formation.localizer import Localizer
from flocking.model.obstacles import Obstacles
from flocking.perception.fleet import CameraFleet
from flocking.quad.fleet import FleetState, QuadFleet
from flocking.quad.setpoint import Setpoint

FloatArray = NDArray[np.float64]


@dataclass
class FlightRecord:
    """Frames of a simulated flight at the monitor rate (lists; stacked by :meth:`arrays`)."""

    t: list[float] = field(default_factory=list)
    q: list[FloatArray] = field(default_factory=list)
    p: list[FloatArray] = field(default_factory=list)
    q_est: list[FloatArray] = field(default_factory=list)
    att: list[FloatArray] = field(default_factory=list)
    rotor: list[FloatArray] = field(default_factory=list)
    ok: list[NDArray[np.bool_]] = field(default_factory=list)

    def append(self, state: FleetState, q_est: FloatArray, ok: NDArray[np.bool_]) -> None:
        """Record one frame.

        Parameters
        ----------
        state : FleetState
            Time [s], positions (n, 3) [m], velocities (n, 3) [m/s], attitudes (n, 4), rotor speeds
            (n, 4) [rad/s]: copied.
        q_est : (n, 3) ndarray, [m]
            The positions the mission sees (estimates, or the truth).
        ok : (n,) bool ndarray
        """
        self.t.append(state.t)
        self.q.append(np.array(state.q))
        self.p.append(np.array(state.p))
        self.q_est.append(np.array(q_est))
        self.att.append(np.array(state.att))
        self.rotor.append(np.array(state.rotor))
        self.ok.append(np.array(ok))

    def arrays(self) -> dict[str, np.ndarray]:
        """``t`` (T,), ``q``, ``p``, ``q_est`` (T, n, 3), ``att`` (T, n, 4), ``rotor`` (T, n, 4),
        ``ok`` (T, n) (False: lost)."""
        return {k: np.array(v) for k, v in vars(self).items()}


class ModelFleet:
    """n simulated quadrotors the mission flies.

    Parameters
    ----------
    quads : QuadFleet
    initial : FleetState
        Vehicles hovering at their starts.
    localizer : Localizer or None
        WSN position estimates; None: the mission sees the true positions.
    velocity_noise : float, [m/s]
        Standard deviation of the reported velocity's noise, per axis.
    rng : numpy.random.Generator
    monitor_hz : int
        Rate of the flight record (and of the safety counts made from it); divides the
        physics rate.
    losses : sequence of (int, float)
        ``(vehicle, t)``: the vehicle's radio dies at simulated time ``t`` [s], at the first
        record frame at or after it (module docstring).
    cameras : CameraFleet or None
        A camera on each vehicle (:mod:`flocking.perception.fleet`): frames are taken at the
        physics tick nearest each ``k / fps`` [s], posed by the true state; the detector is
        given the position estimates, the true attitudes and the velocities with
        ``velocity_noise`` (drawn from the cameras' own generator, so the flight's stream is
        the same as without cameras). None: no camera.
    """

    def __init__(
        self,
        quads: QuadFleet,
        initial: FleetState,
        localizer: Localizer | None,
        velocity_noise: float,
        rng: np.random.Generator,
        monitor_hz: int = 50,
        losses: tuple[tuple[int, float], ...] = (),
        cameras: CameraFleet | None = None,
    ) -> None:
        physics_hz = quads.rates.physics_hz
        if physics_hz % monitor_hz:
            raise ValueError(f"monitor rate {monitor_hz} Hz does not divide {physics_hz} Hz")
        self.quads = quads
        self.state = initial
        self.localizer = localizer
        self.velocity_noise = float(velocity_noise)
        self.rng = rng
        self.ticks_per_frame = physics_hz // monitor_hz
        for vehicle, _ in losses:
            if not 0 <= vehicle < initial.n:
                raise ValueError(f"losses: no vehicle {vehicle} among {initial.n}")
        self.losses = tuple(sorted((float(t), int(v)) for v, t in losses))
        self.lost = np.zeros(initial.n, dtype=bool)
        self._last_seen: dict[int, tuple[float, FloatArray, FloatArray]] = {}
        self._own = np.array(initial.q)  # a lost vehicle's own position target
        self.goals: FloatArray | None = None  # for displays (show_goals)
        self.commanded = Setpoint(position=np.array(initial.q))
        self.setpoint = self.commanded
        self.record = FlightRecord()
        self.cameras = cameras
        self._frame = 0  # index of the next camera frame
        self._lose_due()
        self.record.append(self.state, self._estimate(), ~self.lost)

    @property
    def n(self) -> int:
        """Number of vehicles n."""
        return self.state.n

    def clock(self) -> float:
        """Mission time now [s]: the simulated time of the physics."""
        return self.state.t

    def _estimate(self) -> FloatArray:
        if self.localizer is None:
            return np.array(self.state.q)
        return self.localizer.observe(self.state.t, self.state.q)

    def observe(self) -> Observation:
        """The vehicles now: estimated positions (n, 3) [m], velocities (n, 3) [m/s] with their
        noise, ages (n,) [s]; a lost vehicle's last report, ``ok`` False.
        """
        q = self._estimate()
        p = np.array(self.state.p)
        if self.velocity_noise:
            p = p + self.rng.normal(0.0, self.velocity_noise, size=p.shape)
        age = np.zeros(self.n)
        if self.localizer is not None:
            age += self.state.t - self.localizer.last_update
        for i, (t_seen, q_seen, p_seen) in self._last_seen.items():
            q[i], p[i], age[i] = q_seen, p_seen, self.state.t - t_seen
        ok = np.all(np.isfinite(q), axis=1) & ~self.lost
        return Observation(self.state.t, q, p, age, ok)

    def _lose_due(self) -> None:
        """Kill the radios due by now: the mission keeps their last observation, each vehicle
        holds the position it was last told (no feed-forward)."""
        while self.losses and self.losses[0][0] <= self.state.t + 1e-9:
            _, i = self.losses[0]
            self.losses = self.losses[1:]
            if self.lost[i]:
                continue
            # the last report (no extra noise drawn: the generator's stream stays the same)
            q_seen, p_seen = self._estimate()[i].copy(), np.array(self.state.p[i])
            self._last_seen[i] = (self.state.t, q_seen, p_seen)
            target = self.setpoint.position
            self._own[i] = self.state.q[i] if target is None else target[i]
            self.lost[i] = True
            self._apply()

    def _apply(self) -> None:
        """The setpoint the vehicles fly: the mission's, with each lost vehicle's own hold."""
        sp = self.commanded
        if not self.lost.any():
            self.setpoint = sp
            return
        pos, vel, acc, yaw = sp.expand(self.n)
        pos, vel, acc = np.array(pos), np.array(vel), np.array(acc)
        pos[self.lost] = self._own[self.lost]
        vel[self.lost] = np.nan
        acc[self.lost] = np.nan
        self.setpoint = Setpoint(position=pos, velocity=vel, acceleration=acc, yaw=sp.yaw)

    def command(self, setpoint: Setpoint) -> None:
        """Hand the vehicles their targets; the rows of lost vehicles never reach them."""
        if setpoint.position is not None and self.localizer is not None:
            # the vehicle flies on its estimate: its true position goes to target - error
            error = self._estimate() - self.state.q
            setpoint = Setpoint(
                position=setpoint.position - np.nan_to_num(error),
                velocity=setpoint.velocity,
                acceleration=setpoint.acceleration,
                yaw=setpoint.yaw,
            )
        self.commanded = setpoint
        self._apply()

    def wait_until(self, t: float) -> None:
        """Advance the physics in whole ticks, one record frame at a time, until ``t`` [s]
        (rounded to the nearest physics tick)."""
        hz = self.quads.rates.physics_hz
        target_tick = round(t * hz)
        while self.state.tick < target_tick:
            end = self.state.tick + min(self.ticks_per_frame, target_tick - self.state.tick)
            while self.cameras is not None and self._camera_tick() <= end:
                self._advance_to(self._camera_tick())
                self._capture()
            self._advance_to(end)
            self._lose_due()
            self.record.append(self.state, self._estimate(), ~self.lost)

    def _advance_to(self, tick: int) -> None:
        if tick > self.state.tick:
            hz = self.quads.rates.physics_hz
            self.state = self.quads.advance(
                self.state, self.setpoint, (tick - self.state.tick) / hz
            )

    def _camera_tick(self) -> int:
        assert self.cameras is not None
        return round(self._frame * self.quads.rates.physics_hz / self.cameras.spec.fps)

    def _capture(self) -> None:
        cams = self.cameras
        assert cams is not None
        st = self.state
        vel = np.array(st.p)
        if self.velocity_noise:
            vel = vel + cams.rng.normal(0.0, self.velocity_noise, size=vel.shape)
        cams.capture(st.t, np.array(st.q), np.array(st.att), self._estimate(), vel,
                     np.array(st.p), ~self.lost)  # fmt: skip
        self._frame += 1

    def perceived_obstacles(self) -> Obstacles:
        """The obstacles the cameras report now (none without cameras)."""
        if self.cameras is None:
            return Obstacles.none(3)
        return self.cameras.obstacles()

    def takeoff(self, altitude: FloatArray, timeout: float = 10.0) -> None:
        """The simulated vehicles start hovering: climb (or descend) to ``altitude`` (n,) [m]."""
        target = np.array(self.state.q)
        target[:, 2] = altitude
        self.command(Setpoint(position=target))
        start = self.state.t
        while np.abs(self.state.q[:, 2] - altitude).max() > 0.05:
            if self.state.t - start > timeout:
                raise FleetError(f"takeoff: not at altitude after {timeout:g} s")
            self.wait_until(self.state.t + 0.5)

    def show_goals(self, goals: FloatArray) -> None:
        """Keep each vehicle's goal for displays; nothing is flown from it.

        Parameters
        ----------
        goals : (n, 3) array_like, room [m]
            NaN rows: in no formation.
        """
        self.goals = np.array(goals, dtype=float)

    def hold(self) -> None:
        """Hold every vehicle at its estimated position (position-only target)."""
        self.command(Setpoint(position=self._estimate()))

    def land(self, timeout: float = 20.0) -> None:
        """Descend to the floor (z = 0; the model has no ground contact, so the vehicles end
        hovering there: a landing in all but the touchdown)."""
        target = np.array(self._estimate())
        target[:, 2] = 0.0
        self._own[:, 2] = 0.0  # the lost ones land too, by their own failsafe
        self.command(Setpoint(position=target))
        start = self.state.t
        while self.state.q[:, 2].max() > 0.05:
            if self.state.t - start > timeout:
                raise FleetError(f"land: not down after {timeout:g} s")
            self.wait_until(self.state.t + 0.5)
