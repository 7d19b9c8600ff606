"""Faults on real ArduCopter firmware: a link cut mid-transit, the station killed, a vehicle
that refuses to arm. ArduPilot decides: its GCS failsafe (FS_GCS_ENABLE 5: land, after
FS_GCS_TIMEOUT of its own clock without the station's heartbeat), its pre-arm checks and
their STATUSTEXT. Watched on each vehicle's second link (SERIAL1: heartbeats, its boot
clock, SIM_STATE), which the faults do not touch."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from arducopter_sitl import HOME, REPO, CutRelay, TrueTrack, wait_prearm, write_param
from missions import InTransit, fleet_mission

from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.station import fly_mission
from flocking.mavlink.mav import COPTER_MODES
from flocking.scenarios.toml_io import dumps

pytestmark = [pytest.mark.ardupilot, pytest.mark.realtime]
LAND = COPTER_MODES["LAND"]
FS_GCS_TIMEOUT = 5.0  # [s] ArduCopter's default (the instances keep it)
#: [s] of its clock: ArduCopter's failsafe check runs in its 10 Hz loop, and its LAND shows
#: in the next heartbeat on SERIAL1
FS_SLACK = 0.5
#: [s] of its clock: a message's boot time read here is that of the SYSTEM_TIME before it
#: in the stream (TrueTrack's clock_hz, 25 Hz), at most this early
CLOCK_READ = 0.04
#: [m] the cut mission's formation centre from where the vehicles are (a transit to cut)
TRANSIT = 4.0
#: [s] of mission time into the transit at which the link is cut
TRANSIT_CUT = 1.0
#: [m] the cut vehicle's least distance from its slot then (in transit, not arrived)
FAR_FROM_SLOT = 0.5


def last_heard(track, sysid, before_wall):
    """(wall, boot) of the last station heartbeat ``sysid`` routed on before ``before_wall``."""
    heard = [x for x in track.heard[sysid] if x[0] < before_wall]
    assert heard, f"vehicle {sysid} routed no station heartbeat to its SERIAL1"
    return heard[-1]


def wait_airborne(track, sysids, height=1.3, timeout=120.0) -> None:
    """Until SITL has every vehicle above ``height`` [m] (its true altitude)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if all(
            track.samples[s] and track.samples[s][-1][3] - track.samples[s][0][3] > height
            for s in sysids
        ):
            return
        time.sleep(0.05)
    raise AssertionError(f"not all of {sysids} airborne after {timeout:g} s")


def mission_dict(fleet, urls=None, **station) -> dict:
    m = fleet_mission(fleet)  # validated, then as a dict again for the file / the overrides
    from missions import builtin_dict

    d = builtin_dict("six-arducopter")
    d["vehicle"] = [
        {"sysid": i.sysid, "url": (urls or {}).get(i.sysid, i.url)} for i in fleet.instances
    ]
    d["station"] = {**d["station"], "time_scale": fleet.speedup, "status_every": 0.0, **station}
    assert m.station.time_scale == fleet.speedup
    return d


def centre_away(track, fleet, distance: float, timeout: float = 10.0) -> list[float]:
    """A formation centre (room x East, y North, 0) [m] ``distance`` m North of the vehicles'
    centroid now (SITL's truth; the room's origin is vehicle 1's boot home, HOME). The
    session's fleet is left where the last mission landed it, on the built-in mission's
    slots: a mission to those slots again would have no transit."""
    from flocking.mavlink.frames import ne_offset

    end = time.monotonic() + timeout
    while not all(track.samples[i.sysid] for i in fleet.instances):
        assert time.monotonic() < end, "no SIM_STATE from every vehicle"
        time.sleep(0.05)
    latlon = np.array([track.samples[i.sysid][-1][1:3] for i in fleet.instances])
    ne = ne_offset(np.asarray(HOME[:2], float)[None, :], latlon)
    east, north = ne[:, 1].mean(), ne[:, 0].mean()
    return [float(east), float(north + distance), 0.0]


class CutInTransit(InTransit):
    """Cuts ``relay`` (vehicle ``index``'s link) ``after`` s of mission time into the transit
    (:class:`~missions.InTransit`); :attr:`at_cut` is (mission time, the vehicle's last
    reported room position (3,) [m], its goal (3,) [m]) then."""

    def __init__(self, relay, index: int, after: float):
        super().__init__(after)
        self.relay, self.index = relay, index
        self.at_cut: tuple[float, np.ndarray, np.ndarray] | None = None

    def act(self, fleet, t: float) -> None:
        """Cut the link, noting where the vehicle was."""
        q = np.array(fleet.frames.q[-1][self.index], dtype=float)
        self.at_cut = (t, q, np.array(fleet.goals[self.index], dtype=float))
        self.relay.cut_now()


def test_link_cut_mid_transit_vehicle_lands_by_its_failsafe_others_hold_then_land(
    three_arducopters, tmp_path
):
    fleet = three_arducopters
    cut = fleet.instances[1]  # sysid 2
    relay = CutRelay(cut.port)
    track = TrueTrack(fleet).start()
    d = mission_dict(fleet, {cut.sysid: relay.url}, on_loss="hold", loss_hold=3.0, retries=1)
    d["formation"]["centre"] = centre_away(track, fleet, TRANSIT)
    mission = mission_from_dict(d, "cut test")
    cutter = CutInTransit(relay, 1, after=TRANSIT_CUT)
    try:
        run = fly_mission(mission, tmp_path / "flight", observer=cutter)
        time.sleep(15.0 / fleet.speedup)  # its failsafe's landing, watched on SERIAL1
    finally:
        relay.close()
        track.stop()
    assert cutter.at_cut is not None, "the transit never lasted long enough to cut"
    t_cut, q_cut, goal = cutter.at_cut
    # mid-transit: the vehicle was still far from its slot when its link went
    assert np.linalg.norm(q_cut - goal) > FAR_FROM_SLOT, (q_cut, goal)
    assert run.station["lost"] == [cut.sysid]
    lost = [e for e in run.station["events"] if e["what"] == "lost"]
    assert [e["sysid"] for e in lost] == [cut.sysid]
    assert 3.0 <= lost[0]["silence"] < 3.5  # lost_timeout 3 s of the mission clock
    # ArduPilot's own failsafe landed it: LAND within FS_GCS_TIMEOUT of the last heartbeat
    # that got through, then disarmed on the ground
    landing = track.first_state(cut.sysid, relay.cut_at, lambda mode, armed: mode == LAND)
    assert landing is not None, "its GCS failsafe never switched it to LAND"
    last = last_heard(track, cut.sysid, landing[0])
    # nothing of the station after the cut (sent then, by its clock, however late it was read)
    assert track.sent_wall(cut.sysid, [last[1]])[0] <= relay.cut_at + 0.05
    assert FS_GCS_TIMEOUT - CLOCK_READ <= landing[1] - last[1] <= FS_GCS_TIMEOUT + FS_SLACK
    down = track.first_state(cut.sysid, landing[0], lambda mode, armed: not armed)
    assert down is not None, "it never disarmed"
    # the others held (station events: no loss, landed by the station after loss_hold)
    for h in run.fleet.handles:
        if h.sysid != cut.sysid:
            assert not h.armed and h.mode == "LAND"


def test_killed_station_every_arducopter_lands_by_its_gcs_failsafe(three_arducopters, tmp_path):
    fleet = three_arducopters
    track = TrueTrack(fleet).start()
    path = tmp_path / "mission.toml"
    path.write_text(dumps(mission_dict(fleet, hold=60.0)))
    env = {
        **os.environ,
        "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
    }
    cmd = [sys.executable, "-m", "flocking.cli", "gcs", str(path), "--out", str(tmp_path / "o")]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        wait_airborne(track, [i.sysid for i in fleet.instances])
        time.sleep(2.0 / fleet.speedup)
        t_kill = time.monotonic()
        proc.kill()
        proc.wait(10)
        time.sleep(20.0 / fleet.speedup)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        track.stop()
    for inst in fleet.instances:
        s = inst.sysid
        landing = track.first_state(s, t_kill, lambda mode, armed: mode == LAND)
        assert landing is not None, f"vehicle {s}: its GCS failsafe never switched it to LAND"
        last = last_heard(track, s, landing[0])
        assert track.sent_wall(s, [last[1]])[0] <= t_kill + 0.05  # nothing after its death
        assert FS_GCS_TIMEOUT - CLOCK_READ <= landing[1] - last[1] <= FS_GCS_TIMEOUT + FS_SLACK
        down = track.first_state(s, landing[0], lambda mode, armed: not armed)
        assert down is not None, f"vehicle {s} never disarmed"
        assert track.samples[s][-1][3] - track.samples[s][0][3] < 0.1  # on the ground


def test_a_vehicle_that_refuses_to_arm_is_named_with_its_reason_in_one_line(
    three_arducopters, tmp_path, capsys
):
    from flocking.cli import main

    fleet = three_arducopters
    # vehicle 2's pre-arm check fails: its battery (12.6 V) is below BATT_ARM_VOLT
    write_param(fleet.instances[1], "BATT_ARM_VOLT", 20.0)
    wait_prearm(fleet.instances[1], healthy=False)
    try:
        path = tmp_path / "mission.toml"
        path.write_text(dumps(mission_dict(fleet, origin_wait=5.0)))
        code = main(["gcs", str(path), "--out", str(tmp_path / "o")])
    finally:
        write_param(fleet.instances[1], "BATT_ARM_VOLT", 0.0)
        wait_prearm(fleet.instances[1], healthy=True)
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if not e.startswith("flocking: warning:")]
    assert code == 2
    print(err)
    assert len(err) == 1, err
    assert err[0].startswith("flocking: error: preflight: vehicle 2 is not ready to arm")
    assert "PreArm:" in err[0] and "Battery" in err[0]
    assert not (tmp_path / "o" / "trajectory.npz").exists()
