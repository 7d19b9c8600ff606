"""The station's fleet with cameras: :class:`~flocking.gcs.mavlink_fleet.MavlinkFleet` plus
the obstacles the video links confirmed, and the policy for a stalled video link.

:func:`~flocking.formation.mission.fly_formation` reads ``perceived_obstacles()`` at every
guidance step (``[perception] camera = "on"``: the guidance knows no obstacle but these).

**Stall policy** (``station.video_timeout`` = ``T`` [s mission], default 1):

- a vehicle's video is *stalled* once no frame of it has been processed for more than ``T``
  (frames lost, corrupt, late or unmatched with its telemetry all count as missing);
- until then it flies on, and the obstacles it confirmed are kept as they were (a tracker
  that gets no frame forgets nothing);
- once stalled, it holds position where it was at that moment (a position-only target, no
  velocity or acceleration feed-forward) until its frames come again, when it takes the
  guidance's targets again; its confirmed obstacles are kept meanwhile, and the other
  vehicles fly on. A stall and its end are events in ``metrics.json``
  (``station.video_stalls``: mission time ``t``, ``sysid``, ``what``, the ``silence`` [s]
  and, for a stall, the hold point ``at`` [m]).

Before the flight, preflight waits for a processed frame from every vehicle.
"""

from __future__ import annotations

import threading

import numpy as np

from flocking.gcs.video_link import VideoLinks
from flocking.model.obstacles import Obstacles
from flocking.quad.setpoint import Setpoint


class VideoFleet:
    """A fleet (``MavlinkFleet``) with the video links' obstacles and the stall policy (module
    docstring); every other attribute is the fleet's.

    Parameters
    ----------
    fleet : MavlinkFleet
    video : VideoLinks
    timeout : float, [s mission]
        ``station.video_timeout``.
    """

    def __init__(self, fleet, video: VideoLinks, timeout: float) -> None:
        self.__dict__.update(
            fleet=fleet, video=video, timeout=float(timeout), stalled=np.zeros(fleet.n, bool),
            held_at=np.full((fleet.n, 3), np.nan), stalls=[], _last_q=None,
            _lock=threading.Lock(),
        )  # fmt: skip

    def __getattr__(self, name: str):
        return getattr(self.fleet, name)

    def perceived_obstacles(self) -> Obstacles:
        """The spheres every vehicle's camera confirmed, merged."""
        return self.video.obstacles()

    def observe(self):
        """The fleet's observation (its positions kept for the holds)."""
        obs = self.fleet.observe()
        self.__dict__["_last_q"] = np.array(obs.q, dtype=float)
        return obs

    def _update_stalls(self) -> np.ndarray:
        """The stalled vehicles now; the newly stalled are held where last observed."""
        silent = self.video.silent_for()
        now_stalled = silent > self.timeout
        t = self.fleet.clock()
        q = self._last_q
        for i in np.flatnonzero(now_stalled != self.stalled):
            sysid = int(self.fleet.handles[i].sysid)
            if now_stalled[i]:
                self.held_at[i] = q[i] if q is not None else np.nan
                self.stalls.append({"t": t, "sysid": sysid, "what": "video stalled",
                                    "silence": float(silent[i]),
                                    "at": [float(x) for x in self.held_at[i]]})  # fmt: skip
            else:
                self.held_at[i] = np.nan
                self.stalls.append({"t": t, "sysid": sysid, "what": "video back",
                                    "silence": 0.0})  # fmt: skip
        self.stalled[:] = now_stalled
        return now_stalled

    def command(self, setpoint: Setpoint) -> None:
        """Stream ``setpoint``, a stalled vehicle's row replaced by its hold (module
        docstring)."""
        with self._lock:
            stalled = self._update_stalls() & np.isfinite(self.held_at).all(axis=1)
        if stalled.any():
            setpoint = hold_rows(setpoint, stalled, self.held_at, self.fleet.n)
        self.fleet.command(setpoint)


def hold_rows(setpoint: Setpoint, rows: np.ndarray, at: np.ndarray, n: int) -> Setpoint:
    """``setpoint`` with rows ``rows`` (n,) bool replaced by position-only targets ``at``
    (n, 3) [m] (their velocity, acceleration and yaw NaN: not sent)."""

    def blank(a, width):
        if a is None:
            return np.full((n, width) if width else n, np.nan)
        return np.array(a, dtype=float, copy=True)

    pos = blank(setpoint.position, 3)
    pos[rows] = at[rows]
    out = {"position": pos}
    for name in ("velocity", "acceleration"):
        a = getattr(setpoint, name)
        if a is not None:
            a = blank(a, 3)
            a[rows] = np.nan
        out[name] = a
    yaw = setpoint.yaw
    if yaw is not None:
        yaw = blank(yaw, 0)
        yaw[rows] = np.nan
    return Setpoint(position=out["position"], velocity=out["velocity"],
                    acceleration=out["acceleration"], yaw=yaw)  # fmt: skip


__all__ = ["VideoFleet", "hold_rows"]
