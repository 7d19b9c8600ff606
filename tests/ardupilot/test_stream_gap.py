"""A gap in the station's setpoint stream mid-transit, on real ArduCopter firmware.

ArduCopter flies on its last SET_POSITION_TARGET_LOCAL_NED when no new one comes: it moves the
position target by the velocity and the velocity by the acceleration, until GUID_TIMEOUT of
its own clock has passed with no target, then holds the position target it has reached
(``ModeGuided::posvelaccel_control_run``, docs/ardupilot.md). With ArduCopter's default of
3 s a stall of the station carried one vehicle 3.5 m past its target towards another. The
station writes ``station.guid_timeout`` (0.5 s) in preflight: through a gap every vehicle
stops flying on within that and its braking, and the formation still forms once the stream
is back. The gap is made by relays that drop the station's SET_POSITION_TARGET_LOCAL_NED (its
sender stalled; its heartbeats still pass, so ArduCopter's GCS failsafe does not land them, and
the vehicles' telemetry still comes, so none is lost); it is judged on ArduPilot's clock and
SITL's true positions (SIM_STATE on each vehicle's second link).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from arducopter_sitl import HOME, CutRelay, TrueTrack
from missions import InTransit
from test_faults import TRANSIT, TRANSIT_CUT, centre_away, mission_dict

from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.station import fly_mission
from flocking.mavlink.frames import ne_offset
from flocking.quad.params import preset

pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
#: [s] of mission time without a setpoint: GUID_TIMEOUT, the braking after it and the hold
GAP = 5.0
#: [s] of ArduCopter's clock: from the timeout to a stop from the transit's speed (measured
#: here: 0.9 s from 1.2 m/s; ArduCopter's position controller overshoots the position target
#: it holds, then comes back to it)
BRAKE = 1.5
#: [m] how far a stopped vehicle may be from where it stopped: SIM_STATE's resolution
#: (1e-7 deg, about 1 cm) and its hover's drift over the rest of the gap
STILL = 0.05


class GapInTransit(InTransit):
    """``after`` s of mission time into the transit (:class:`~missions.InTransit`), every
    relay drops the station's setpoints for ``gap`` s of mission time (``gap / speedup`` of
    wall time); :attr:`gap` is then the wall times it began and ended."""

    def __init__(self, relays, after: float, gap: float, speedup: float):
        super().__init__(after)
        self.relays, self.wall_gap = relays, gap / speedup
        self.gap: tuple[float, float] | None = None

    def act(self, fleet, t: float) -> None:
        """Start the gap on every relay at once."""
        start = time.monotonic()
        for r in self.relays:
            r.drop_setpoints(self.wall_gap, start)
        self.gap = (start, start + self.wall_gap)


def true_track_on_boot_clock(track, sysid):
    """(boot times (k,) [s], send wall times (k,) [s], true East/North (k, 2) [m]) of
    ``sysid``'s SIM_STATE samples."""
    n = min(len(track.samples[sysid]), len(track.sample_boot[sysid]))
    a = np.array(track.samples[sysid][:n], dtype=float).reshape(-1, 4)
    boot = np.array(track.sample_boot[sysid][:n], dtype=float)
    ne = ne_offset(np.asarray(HOME[:2], float)[None, :], a[:, 1:3])
    return boot, track.sent_wall(sysid, boot), ne


def test_a_gap_in_the_stream_stops_every_arducopter_within_guid_timeout(
    three_arducopters, tmp_path
):
    fleet = three_arducopters
    relays = [CutRelay(i.port) for i in fleet.instances]
    track = TrueTrack(fleet).start()
    d = mission_dict(fleet, {i.sysid: r.url for i, r in zip(fleet.instances, relays, strict=True)})
    d["formation"]["centre"] = centre_away(track, fleet, TRANSIT)
    mission = mission_from_dict(d, "stream gap test")
    g = mission.station.guid_timeout
    gapper = GapInTransit(relays, TRANSIT_CUT, GAP, fleet.speedup)
    try:
        run = fly_mission(mission, tmp_path / "flight", observer=gapper)
    finally:
        for r in relays:
            r.close()
        track.stop()
    assert gapper.gap is not None, "the transit never lasted long enough for the gap"
    assert run.result.plan.lost_coast == pytest.approx(g)
    # their telemetry came and their failsafe stayed quiet: none lost, none left GUIDED
    assert run.station["lost"] == [], run.station["events"]
    for inst in fleet.instances:
        boot, sent, ne = true_track_on_boot_clock(track, inst.sysid)
        b0, b1 = np.interp(gapper.gap, sent, boot)  # the gap on this vehicle's clock
        assert b1 - b0 > g + BRAKE + 0.5, (inst.sysid, b1 - b0)  # long enough to judge

        def at(b, boot=boot, ne=ne):
            return np.array([np.interp(b, boot, ne[:, c]) for c in range(2)])

        # its speed into the gap and while it flew on [m/s] (over 0.2 s: SIM_STATE's 1 cm)
        mids = np.arange(b0 - 0.1, b0 + g + 1e-9, 0.05)
        v0 = max(np.linalg.norm(at(t + 0.1) - at(t - 0.1)) / 0.2 for t in mids)
        assert v0 > 0.3, (inst.sysid, v0)  # in transit
        inside = (boot >= b0) & (boot <= b1)
        travel = np.linalg.norm(ne[inside] - at(b0), axis=1)
        # it flew on at most GUID_TIMEOUT and its braking at that speed (ArduCopter's
        # default of 3 s: 3 s and more)...
        assert travel.max() <= v0 * (g + BRAKE), (inst.sysid, travel.max(), v0)
        # ...and got no further once stopped: it holds the target it had reached
        stopped = boot[inside] >= b0 + g + BRAKE
        assert travel[stopped].max() <= np.linalg.norm(at(b0 + g + BRAKE) - at(b0)) + STILL

    # the stream back, the formation formed and held, and no two bodies ever met
    log, m = run.result.log, run.result.metrics
    assert log.t_reached is not None, "the formation was never held after the gap"
    assert m["formation_rms_final"] < mission.scenario.simulation.tolerance
    body = preset(mission.scenario.vehicles.preset).diameter
    assert m["min_separation"] > body  # the vehicles' own reports
    walls, q_all = track.fleet_positions(fleet.instances[0].home)  # SITL's truth
    n = len(fleet.instances)
    gaps = np.linalg.norm(q_all[:, :, None] - q_all[:, None, :], axis=-1)
    gaps[:, np.arange(n), np.arange(n)] = np.inf
    k, i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    assert gaps.min() > body, (gaps.min(), (i, j), f"{walls[k] - gapper.gap[0]:+.2f} s wall")
    for h in run.fleet.handles:
        assert not h.armed and h.mode == "LAND"
