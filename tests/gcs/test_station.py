"""The ground station (flocking gcs) flying simulated ArduCopters: six on one shared port and
on one port each, through the formation mission, with its preflight refusals."""

from __future__ import annotations

import json

import matplotlib
import numpy as np
import pytest
from stationtest import make_mission, mission_dict, record_setpoints

from flocking.gcs.mavlink_fleet import attitude_quaternion, type_mask
from flocking.gcs.preflight import PreflightError
from flocking.gcs.station import fly_mission
from flocking.mavlink.mav import TYPE_MASK_POS_VEL, TYPE_MASK_POSITION
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import M, free_udp_port, mavutil

matplotlib.use("Agg")

CLOCK_SCALE = 5.0  # the missions' station.time_scale: wall-second timeouts alike
N = 6


def _fleet_for(fleets, topology, n=N, **kw):
    """Simulated vehicles and the mission URLs the station listens on."""
    kw.setdefault("plant", PointMassPlant())
    kw.setdefault("time_scale", 5.0)
    if topology == "shared port":
        port = free_udp_port()
        fleet = fleets(f"udpout:127.0.0.1:{port}", count=n, **kw)
        return fleet, [f"udpin:127.0.0.1:{port}"] * n
    ports = [free_udp_port() for _ in range(n)]
    fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=n, **kw)
    return fleet, [f"udpin:127.0.0.1:{p}" for p in ports]


def test_type_masks_are_ardupilots():
    assert type_mask(True, False, False, False) == TYPE_MASK_POSITION == 3576
    assert type_mask(True, True, False, False) == TYPE_MASK_POS_VEL == 3520
    # position, velocity and acceleration, with a heading
    assert type_mask(True, True, True, True) == M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE


def test_attitude_quaternion_tilt_and_heading():
    from flocking.formation.metrics import tilt_deg
    from flocking.quad.rotation import yaw_of

    q = attitude_quaternion([0.0, np.radians(10), 0.0], [0.0, 0.0, np.radians(-20)], [0.3] * 3)
    assert np.allclose(tilt_deg(q[None])[0], [0.0, 10.0, 20.0])
    assert np.allclose(yaw_of(q[:1]), 0.3)


@pytest.mark.parametrize("topology", ["shared port", "port each"])
def test_six_vehicles_fly_the_formation_and_land(clock, fleets, tmp_path, topology):
    fleet, urls = _fleet_for(fleets, topology)
    arrivals = record_setpoints(fleet)
    mission = make_mission(urls)
    run = fly_mission(mission, tmp_path / "flight", clock=fleet.clock)
    result, st, mf = run.result, run.station, run.fleet
    # every vehicle took off to 1.5 m +- 5 cm, reached its slot and is down and disarmed
    first = np.searchsorted(mf.frames.arrays()["t"], result.log.t_start)
    z0 = mf.frames.arrays()["q"][first][:, 2]
    assert np.abs(z0 - 1.5).max() < 0.05
    assert result.log.t_reached is not None and not result.log.lost
    assert result.metrics["formation_rms_final"] < 0.1
    assert result.metrics["collision_steps"] == 0
    snap = fleet.snapshot()
    assert not snap.armed.any() and snap.mode == ("LAND",) * N
    assert (snap.q[:, 2] < 0.05).all()
    # the vehicles are where the mission's goals are (room frame), within the tolerance
    goals = result.log.goals
    assert mf.goals is not None and np.allclose(mf.goals, goals)
    # setpoints: each vehicle acted on exactly the ones addressed to it, at 10 Hz +- 10%
    for i, ap in enumerate(fleet.autopilots):
        assert ap.setpoints_accepted + ap.setpoints_ignored == mf.sent[i]
        assert ap.setpoints_accepted >= 0.9 * mf.sent[i]
        t = np.asarray(arrivals[i])
        rate = (len(t) - 1) / (t[-1] - t[0])
        assert 9.0 <= rate <= 11.0, rate
    assert sum(ap.setpoints_accepted for ap in fleet.autopilots) <= mf.sent.sum()
    assert 9.0 <= st["setpoint_hz_achieved"] <= 11.0
    # the run folder of a simulated formation run, and the tlog read back in order
    out = tmp_path / "flight"
    for name in ("trajectory.npz", "metrics.json", "flight.png", "scenario.toml", "flight.tlog"):
        assert (out / name).is_file()
    marker = json.loads((out / "complete.json").read_text())  # written last, after the .tlog
    assert "flight.tlog" in marker["files"] and "flight.png" in marker["files"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["vehicles"] == N and metrics["station"]["lost"] == []
    traj = np.load(out / "trajectory.npz")
    assert traj["q"].shape[1:] == (N, 3) and any(k.endswith("goal_q") for k in traj.files)
    back = mavutil.mavlink_connection(str(run.tlog))
    read = []
    while (m := back.recv_match()) is not None:
        read.append(m)
    back.close()
    assert len(read) == run.tlog_messages > 1000
    kinds = {m.get_type() for m in read}
    assert {"SET_POSITION_TARGET_LOCAL_NED", "COMMAND_ACK", "PARAM_VALUE", "HEARTBEAT"} <= kinds
    stamps = [m._timestamp for m in read]
    assert stamps == sorted(stamps)
    sent = [m for m in read if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(sent) == mf.sent.sum()
    assert {m.type_mask for m in sent} <= {
        TYPE_MASK_POSITION,
        0b1100_0000_0000,
    }  # hold; guidance p, v, a


# --- refusals: one line, nothing armed ---------------------------------------------------
def _refused(fleets, tmp_path, match, fleet_kw=None, station=None, n=3):
    fleet, urls = _fleet_for(fleets, "shared port", n=n, **(fleet_kw or {}))
    mission = make_mission(urls, **(station or {}))
    with pytest.raises(PreflightError, match=match) as err:
        fly_mission(mission, tmp_path / "refused", clock=fleet.clock)
    assert "\n" not in str(err.value)
    assert not fleet.snapshot().armed.any()
    return fleet


def test_refuses_a_vehicle_without_gcs_failsafe(clock, fleets, tmp_path):
    _refused(fleets, tmp_path, "FS_GCS_ENABLE is 0", station={"set_params": {}})


def test_refuses_a_vehicle_listening_to_another_station(clock, fleets, tmp_path):
    _refused(fleets, tmp_path, "SYSID_MYGCS is 254", fleet_kw={"params": {"SYSID_MYGCS": 254}})


def test_refuses_two_vehicles_with_one_system_id(clock, fleets, tmp_path):
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    a = fleets(url, count=3, plant=PointMassPlant(), time_scale=5.0)
    b = fleets(url, count=1, plant=PointMassPlant(), time_scale=5.0)
    mission = make_mission([f"udpin:127.0.0.1:{port}"] * 3)
    with pytest.raises(PreflightError, match="duplicate system ids \\[1\\]"):
        fly_mission(mission, tmp_path / "dup", clock=clock)
    assert not a.snapshot().armed.any() and not b.snapshot().armed.any()


def test_refuses_two_links_with_one_system_id(clock, fleets, tmp_path):
    ports = [free_udp_port(), free_udp_port()]
    for p, ids in zip(ports, ([1, 2], [1, 3]), strict=True):
        fleets(f"udpout:127.0.0.1:{p}", count=2, sysids=ids, plant=PointMassPlant(), time_scale=5.0)
    d = mission_dict([f"udpin:127.0.0.1:{p}" for p in (ports[0], ports[0], ports[1])])
    from flocking.gcs.mission_file import mission_from_dict

    with pytest.raises(PreflightError, match="heard on more than one link"):
        fly_mission(mission_from_dict(d, "test"), tmp_path / "dup2", clock=clock)


def test_refuses_duplicate_ids_in_the_mission_file(tmp_path):
    d = mission_dict(["udpin:127.0.0.1:9"] * 3)
    d["vehicle"][1]["sysid"] = 1
    from flocking.gcs.mission_file import mission_from_dict

    with pytest.raises(PreflightError, match="in the mission"):
        fly_mission(mission_from_dict(d, "test"), tmp_path / "dup3")


def test_refuses_a_radio_budget_above_the_link_rate(tmp_path, capsys):
    """Through the command line: one line, exit code 2, before any vehicle is contacted."""
    from flocking.cli import main

    path = tmp_path / "m.toml"
    from flocking.scenarios.toml_io import dumps

    path.write_text(dumps(mission_dict([f"udpin:127.0.0.1:{free_udp_port()}"] * N)))
    code = main(["gcs", str(path), "--out", str(tmp_path / "o"), "--set", "station.link_rate=7200"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and "radio budget" in err[0] and "7200 B/s" in err[0]


class _PlanMade(Exception):
    """Raised by a stand-in for warm_up: the plan is made, nothing has flown."""


def test_preflight_writes_guid_timeout_and_the_lost_coast_is_that(
    clock, fleets, tmp_path, monkeypatch
):
    """GUID_TIMEOUT bounds how long a vehicle flies on its last target when the stream stops
    (ArduCopter's default, 3 s, carried one 3.5 m towards another through a stall:
    docs/ardupilot.md). Preflight writes ``station.guid_timeout`` to every vehicle, whatever
    it had, and the plan's lost_coast (the lost sphere's cap) is the value read back."""
    import flocking.gcs.station as station

    fleet, urls = _fleet_for(fleets, "port each", n=3)
    fleet.autopilots[1].params.set("GUID_TIMEOUT", 10.0)
    plans = []

    def capture(plan):
        plans.append(plan)
        raise _PlanMade

    monkeypatch.setattr(station, "warm_up", capture)
    with pytest.raises(_PlanMade):
        fly_mission(make_mission(urls, guid_timeout=0.7), tmp_path / "flight", clock=fleet.clock)
    assert plans[0].lost_coast == pytest.approx(0.7)  # (REAL32 on the wire)
    assert [a.params["GUID_TIMEOUT"] for a in fleet.autopilots] == pytest.approx([0.7] * 3)
    assert not fleet.snapshot().armed.any()


def test_a_vehicle_that_keeps_its_own_guid_timeout_is_refused(clock, fleets, tmp_path, monkeypatch):
    """A vehicle that will not take the station's GUID_TIMEOUT would fly on longer than the
    station plans for through a gap: one line naming it, nothing armed."""
    fleet, urls = _fleet_for(fleets, "port each", n=3)
    params = fleet.autopilots[2].params
    keep = params.set
    monkeypatch.setattr(
        params, "set", lambda name, value: True if name == "GUID_TIMEOUT" else keep(name, value)
    )
    mission = make_mission(urls, retries=1, command_timeout=0.5)
    with pytest.raises(PreflightError, match="vehicle 3: .*GUID_TIMEOUT"):
        fly_mission(mission, tmp_path / "flight", clock=fleet.clock)
    assert not fleet.snapshot().armed.any()
