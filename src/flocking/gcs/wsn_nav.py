"""WSN positions as the vehicles' external navigation: the ground station's side.

A thread takes each vehicle's newest ranges from a :class:`~flocking.gcs.range_source.
RangeSource`, at most ``rate`` broadcasts per second of the source's clock (its stamps: a
source at the rate has every broadcast used, a faster one is thinned), estimates its position
with the mission's estimator (:func:`flocking.formation.localizer.estimate_positions`, the
simulator's code), keeps the estimate for the mission's observations, and sends it to the vehicle as
VISION_POSITION_ESTIMATE (room -> local NED through :class:`~flocking.mavlink.frames.RoomFrame`),
so that a vehicle with EK3_SRC1_POSXY = 6 flies on it.

The message carries:

- ``usec``: the source's stamp of the broadcast the estimate comes from;
- ``x, y, z``: the estimate in the vehicle's local NED frame;
- ``roll, pitch, yaw``: the vehicle's own latest ATTITUDE (the WSN measures no attitude);
- ``covariance``: the position block is the Cramer-Rao bound at the estimate, ``J^-1`` with
  ``J = sum_i u_i u_i^T / sigma_i^2`` over the nodes that received the broadcast (rotated to
  NED): the NLS estimator's asymptotic covariance, a lower bound for LLS and the paper's
  estimator; the attitude variances are pi^2 rad^2 (unknown). ArduPilot turns the position
  block into one noise figure (``cbrt(c_xx^2 + c_yy^2 + c_zz^2)``) floored by VISO_POS_M_NSE.

An estimate is sent only for a new broadcast: a vehicle whose ranges stop gets no fixes, and
its EKF failsafe (not the station) lands it.
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray

from flocking.base.clock import INF, Clock, ClockThread, WallClock
from flocking.formation.localizer import estimate_positions
from flocking.gcs.range_source import RangeFrame, RangeSource
from flocking.gcs.vehicle_handle import VehicleHandle
from flocking.localization import Layout, fisher_information
from flocking.mavlink.frames import RoomFrame
from flocking.mavlink.mav import mavlink

FloatArray = NDArray[np.float64]
M = mavlink
UNKNOWN_ANGLE_VARIANCE = float(np.pi**2)  # [rad^2]
#: VISION_POSITION_ESTIMATE.covariance indices (6x6 upper triangle, row-major)
POS_BLOCK = ((0, 0, 0), (1, 0, 1), (2, 0, 2), (6, 1, 1), (7, 1, 2), (11, 2, 2))
ANGLE_DIAGONAL = (15, 18, 20)


def position_covariance(layout: Layout, q: FloatArray, ranges: FloatArray) -> FloatArray | None:
    """The Cramer-Rao covariance (3, 3) [m^2] of a position estimate at room ``q`` (3,) from
    the nodes whose ``ranges`` (m,) are finite; None when they do not fix the position."""
    mask = np.isfinite(ranges)
    J = fisher_information(layout.anchors, q, layout.sigmas, mask)
    lam = np.linalg.eigvalsh(J)
    if lam[0] <= 1e-9 * max(lam[-1], 1e-300):
        return None
    return np.linalg.inv(J)


def covariance_field(cov_room: FloatArray | None, room: RoomFrame) -> list[float]:
    """VISION_POSITION_ESTIMATE.covariance (21,) from a room-frame position covariance:
    ``C_ned = R C R^T`` (R the room -> NED rotation); NaN first when unknown."""
    out = [0.0] * 21
    if cov_room is None:
        out[0] = float("nan")
        return out
    c = room.vec_to_ned(room.vec_to_ned(cov_room).T)  # R C R^T
    for k, a, b in POS_BLOCK:
        out[k] = float(c[a, b])
    for k in ANGLE_DIAGONAL:
        out[k] = UNKNOWN_ANGLE_VARIANCE
    return out


class WsnNavigator:
    """Estimates every vehicle's position from its WSN ranges and feeds it back to it.

    Parameters
    ----------
    layout : Layout
        The mission's reference nodes (``[localization] layout`` and ``sigma``).
    method : str
        ``[localization] estimator``.
    rate : float, [Hz]
        ``[localization] rate``: estimates (and VISION_POSITION_ESTIMATEs) per vehicle per
        mission second, at most.
    room : RoomFrame
    clock : Clock or float
        Mission time (the handles'); a number is a wall clock's time scale.
    faults : Faults or None
        Where the estimator thread records an unexpected exception (instead of dying with
        it); the station acts on it.
    """

    THREAD = "station WSN"

    def __init__(
        self,
        layout: Layout,
        method: str,
        rate: float,
        room: RoomFrame,
        clock: Clock | float = 1.0,
        faults=None,
    ):
        self.layout = layout
        self.method = method
        self.rate = float(rate)
        self.room = room
        if not hasattr(clock, "now"):
            clock = WallClock(float(clock))
        self.clock = clock
        self.time_scale = clock.time_scale
        self.handles: list[VehicleHandle] = []
        self.source: RangeSource | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: ClockThread | None = None
        self.faults = faults

    # ------------------------------------------------------------------ set-up
    def attach(self, handles: list[VehicleHandle], source: RangeSource) -> WsnNavigator:
        """The vehicles (mission order) and where their ranges come from; starts the thread."""
        n = len(handles)
        self.handles, self.source = list(handles), source
        self.q = np.full((n, 3), np.nan)  # room [m]
        self.cov: list[FloatArray | None] = [None] * n
        self.fixed_at = np.full(n, -np.inf)  # clock time the estimate's ranges arrived
        self.stamps: list[int | None] = [None] * n
        self.sent_at: list[list[float]] = [[] for _ in range(n)]  # clock times
        self.wrong_count: dict[int, int] = {}  # vehicle -> ranges per frame, if not m
        self._next = np.full(n, -np.inf)  # [us] source stamp from which the next is used
        run = self._run if self.faults is None else self.faults.guard(self._run, self.THREAD)
        self._thread = self.clock.start_thread(run, self.THREAD)
        return self

    def stop(self) -> None:
        """Stop the estimator thread."""
        self._stop.set()
        self.clock.notify()
        if self._thread is not None:
            self.clock.join(self._thread, self.clock.now() + self.clock.from_wall(2.0))

    @property
    def n(self) -> int:
        """Number of vehicles n."""
        return len(self.handles)

    # ------------------------------------------------------------------ what the mission reads
    def estimates(self) -> tuple[FloatArray, FloatArray]:
        """The latest estimates (n, 3) room [m] (NaN before the first) and their ages (n,)
        [s, mission time] since their ranges arrived."""
        with self._lock:
            q, fixed = self.q.copy(), self.fixed_at.copy()
        return q, self.clock.now() - fixed

    def has_estimate(self, i: int) -> bool:
        """Whether vehicle ``i`` has a position estimate yet."""
        with self._lock:
            return bool(np.all(np.isfinite(self.q[i])))

    def height_sd(self, i: int) -> float:
        """Predicted standard deviation [m] of vehicle ``i``'s height estimate (the bound's
        z variance at its latest estimate); inf without one."""
        with self._lock:
            c = self.cov[i]
        return float(np.sqrt(c[2, 2])) if c is not None else float("inf")

    def rate_achieved(self, t_from: float, t_to: float) -> list[float | None]:
        """Estimates sent per mission second to each vehicle between two clock times [s]."""
        out: list[float | None] = []
        with self._lock:
            for sent in self.sent_at:
                t = np.asarray([s for s in sent if t_from <= s <= t_to])
                span = t[-1] - t[0] if len(t) > 1 else 0.0
                out.append(float((len(t) - 1) / span) if span > 0 else None)
        return out

    # ------------------------------------------------------------------ the thread
    def _run(self) -> None:
        period = 1e6 / self.rate  # [us] of the source's clock between estimates
        while True:
            self.clock.wait_for(self._fresh, INF)
            if self._stop.is_set():
                return
            for i in range(self.n):
                frame = self.source.latest(i)
                if frame is None or frame.stamp == self.stamps[i]:
                    continue
                back = self.stamps[i] is not None and frame.stamp < self.stamps[i]  # a reboot
                self.stamps[i] = frame.stamp
                if len(frame.ranges) != len(self.layout.nodes):
                    self.wrong_count[i] = len(frame.ranges)
                    continue
                if frame.stamp < self._next[i] - 0.25 * period and not back:
                    continue  # a source faster than the rate: thinned
                # on schedule, one period after the last (a quarter early allowed for jitter);
                # after a gap, half a period after this one
                first = back or not np.isfinite(self._next[i])
                self._next[i] = (
                    frame.stamp + period
                    if first
                    else max(self._next[i] + period, frame.stamp + 0.5 * period)
                )
                self._fix(i, frame)

    def _fresh(self) -> bool:
        """Stopped, or a broadcast not yet looked at."""
        if self._stop.is_set():
            return True
        for i in range(self.n):
            frame = self.source.latest(i)
            if frame is not None and frame.stamp != self.stamps[i]:
                return True
        return False

    def _fix(self, i: int, frame: RangeFrame) -> None:
        q = estimate_positions(self.method, self.layout, frame.ranges[None, :])[0]
        if not np.all(np.isfinite(q)):
            return  # the estimator failed on these ranges: no fix (the last one ages)
        cov = position_covariance(self.layout, q, frame.ranges)
        with self._lock:
            self.q[i], self.cov[i], self.fixed_at[i] = q, cov, frame.received
        h = self.handles[i]
        att = h.latest.get("ATTITUDE")
        roll, pitch, yaw = (att.roll, att.pitch, att.yaw) if att is not None else (0.0, 0.0, 0.0)
        x, y, z = (float(v) for v in self.room.pos_to_ned(q))
        h.send(
            M.MAVLink_vision_position_estimate_message(
                frame.stamp, x, y, z, roll, pitch, yaw, covariance_field(cov, self.room), 0
            )
        )
        with self._lock:
            self.sent_at[i].append(self.clock.now())
        self.clock.notify()
