"""WSN ranges for ArduCopter SITL: drawn from SITL's true positions (SIM_STATE, through
:class:`~arducopter_sitl.TrueTrack`) with the project's ranging model, as the room's reference
nodes would measure them: the station's :class:`~flocking.gcs.range_source.RangeSource`."""

from __future__ import annotations

import threading
import time

import numpy as np

from flocking.gcs.range_source import RangeFrame
from flocking.localization.ranging import RangingModel, simulate_ranges


class TrueRanges:
    """Ranges of every vehicle at ``rate`` [Hz of ArduPilot's clock, speedup x wall].

    Parameters
    ----------
    track : TrueTrack
        Started; its vehicles in the mission's order.
    layout : Layout
        The reference nodes (room frame) and their noise.
    room_origin : (lat, lon, alt)
        The room's origin (``station.origin``); room yaw 0 (x East, y North).
    speedup : float
    seed : int
    model : RangingModel
    """

    def __init__(self, track, layout, room_origin, speedup, seed=0, model=None):
        self.track = track
        self.layout = layout
        self.room_origin = room_origin
        self.speedup = float(speedup)
        self.model = model or RangingModel()
        self.sysids = [inst.sysid for inst in track.fleet.instances]
        self.rngs = [np.random.default_rng([seed, s]) for s in self.sysids]
        self.frames: list[RangeFrame | None] = [None] * len(self.sysids)
        self.rate = [0.0] * len(self.sysids)
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="true ranges", daemon=True)
        self._thread.start()

    def __call__(self, handles):
        """The station's factory call (``fly_mission(..., range_source=...)``)."""
        assert [h.sysid for h in handles] == self.sysids
        return self

    def start(self, i: int, rate: float) -> None:
        self.rate[i] = float(rate)

    def latest(self, i: int) -> RangeFrame | None:
        return self.frames[i]

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def _newest(self, sysid: int) -> np.ndarray:
        """Room position (3,) [m] of ``sysid``'s newest SIM_STATE (height above its first)."""
        from flocking.mavlink.frames import ne_offset

        samples = self.track.samples[sysid]
        _, lat, lon, alt = samples[-1]
        n, e = ne_offset(np.asarray(self.room_origin[:2], float), np.array([lat, lon]))
        return np.array([e, n, alt - samples[0][3]])

    def _run(self) -> None:
        nxt = [0.0] * len(self.sysids)
        while not self._stop.is_set():
            now = time.monotonic()
            for i, sysid in enumerate(self.sysids):
                if self.rate[i] <= 0 or now < nxt[i] or not self.track.samples[sysid]:
                    continue
                nxt[i] = max(nxt[i] + 1.0 / (self.rate[i] * self.speedup), now)
                q = self._newest(sysid)
                lay = self.layout
                r = simulate_ranges(q, lay.anchors, lay.sigmas, self.model, self.rngs[i])
                stamp = int((now - self._t0) * self.speedup * 1e6)
                self.frames[i] = RangeFrame(stamp, now, r.ranges[0])
            self._stop.wait(0.005)
