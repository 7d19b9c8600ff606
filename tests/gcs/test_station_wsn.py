"""The ground station with WSN localization on: six simulated vehicles relay the ranges the
room's nodes measure (flocking sitl --wsn), the station estimates their positions, flies the
mission on the estimates and feeds them back as VISION_POSITION_ESTIMATE; the vehicles'
EKFs fly on them. The truth is read in-process from the simulated fleet."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from stationtest import mission_dict

from flocking.gcs.mission_file import mission_from_dict
from flocking.gcs.preflight import PreflightError
from flocking.gcs.station import fly_mission
from flocking.localization import builtin_layout, crlb_rmse
from flocking.mavlink.mav import mavlink
from flocking.mavlink.wsn_ranges import WsnConfig
from flocking.quad.vehicle_plant import PointMassPlant
from flocking.sitl.sim_vehicle import grid_positions
from mavtest import free_udp_port, mavutil

CLOCK_SCALE = 5.0  # the missions' station.time_scale: wall-second timeouts alike
N = 6
SCALE = 5.0
#: the flight test's time scale: the vehicles' fixes time out after 0.5 s of simulated time
#: (EXTNAV_TIMEOUT), which at x5 is 100 ms of wall time, less than a loaded machine may hold
#: the station's WSN thread off the CPU (measured: 0.3 s at load 4-6); at x2.5 it is 200 ms
FLIGHT_SCALE = 2.5
#: what the station may set (ArduPilot switches EKF sources live) ...
EKF_SOURCES = {"EK3_SRC1_POSXY": 6, "EK3_SRC1_POSZ": 6}
#: ... and a vehicle booted for external navigation (VISO_TYPE is read at boot only)
EXTNAV = {**EKF_SOURCES, "VISO_TYPE": 1}
LOCALIZATION = {"enabled": True, "layout": "paper-room", "estimator": "nls", "sigma": 0.1}


def wsn_mission(urls, localization=None, scale=SCALE, **station):
    d = mission_dict(urls, scale=scale, **station)
    d["localization"] = {**LOCALIZATION, "rate": 10.0, **(localization or {})}
    d["formation"]["centre"] = [5.0, 4.0, 0.0]  # the middle of the 10 m x 8 m room
    # the mission sees estimates (RMSE about 0.075 m at the slots): held within 0.2 m
    d["simulation"]["tolerance"] = 0.2
    return mission_from_dict(d, "wsn test mission")


def wsn_fleet(fleets, n=N, layout="paper-room", shared=False, wsn=True, **kw):
    """Simulated vehicles standing inside the room, one port each (or one shared)."""
    kw.setdefault("plant", PointMassPlant())
    kw.setdefault("time_scale", SCALE)
    kw.setdefault("positions", grid_positions(n) + [2.0, 2.0, 0.0])
    if wsn:
        kw["wsn"] = WsnConfig(builtin_layout(layout).with_sigma(0.1), seed=1)
    if shared:
        port = free_udp_port()
        return fleets(f"udpout:127.0.0.1:{port}", count=n, **kw), [f"udpin:127.0.0.1:{port}"] * n
    ports = [free_udp_port() for _ in range(n)]
    fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=n, **kw)
    return fleet, [f"udpin:127.0.0.1:{p}" for p in ports]


class TruthRecorder:
    """Samples the simulated fleet (truth, each EKF's position, modes) in a thread."""

    def __init__(self, fleet):
        self.fleet, self.samples = fleet, []
        self._stop = threading.Event()
        self._thread = fleet.clock.start_thread(self._run, "truth recorder")

    def _run(self):
        c = self.fleet.clock
        while not self._stop.is_set():
            self.samples.append(self.fleet.snapshot())
            c.wait_for(self._stop.is_set, c.now() + c.from_wall(0.01))

    def stop(self):
        self._stop.set()
        c = self.fleet.clock
        c.notify()
        c.join(self._thread, c.now() + c.from_wall(2.0))


def record_calls(fleet, method: str, keep=lambda args, out: True) -> list[list[float]]:
    """Simulated times at which each vehicle's ``method(*args, now)`` ran and ``keep(args,
    out)`` held (``out``: what it returned); wraps the method on every autopilot."""
    times: list[list[float]] = []
    for ap in fleet.autopilots:
        got: list[float] = []
        times.append(got)
        orig = getattr(ap, method)

        def wrapped(*args, orig=orig, got=got):
            out = orig(*args)
            if keep(args[:-1], out):
                got.append(args[-1])
            return out

        setattr(ap, method, wrapped)
    return times


def record_fixes(fleet) -> list[list[float]]:
    """When each vehicle received a VISION_POSITION_ESTIMATE."""
    return record_calls(fleet, "_on_vision_position_estimate")


def record_ranges(fleet) -> list[list[float]]:
    """When each vehicle sent its WSN ranges (DEBUG_FLOAT_ARRAY)."""
    return record_calls(
        fleet,
        "_message",
        lambda args, m: (
            args[0] == mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY and m is not None and m is not False
        ),
    )


def rate_between(times, t0: float, t1: float) -> float:
    t = np.asarray(times)
    t = t[(t > t0) & (t < t1)]
    return (len(t) - 1) / (t[-1] - t[0])


def test_six_vehicles_fly_the_formation_on_wsn_estimates(clock, fleets, tmp_path):
    # ArduCopter defaults but VISO_TYPE 1 (booted for the fixes, as flocking sitl --wsn): the
    # station sets the EKF sources
    fleet, urls = wsn_fleet(fleets, time_scale=FLIGHT_SCALE)
    assert all(ap.params["EK3_SRC1_POSXY"] == 3 for ap in fleet.autopilots)
    fixes = record_fixes(fleet)
    ranges = record_ranges(fleet)
    mission = wsn_mission(
        urls, scale=FLIGHT_SCALE, hold=2.0, set_params={"FS_GCS_ENABLE": 5, **EKF_SOURCES}
    )
    truth = TruthRecorder(fleet)
    try:
        run = fly_mission(mission, tmp_path / "flight", clock=fleet.clock)
    finally:
        truth.stop()
    result, mf = run.result, run.fleet
    goals = result.log.goals
    assert result.log.t_reached is not None and not result.log.lost
    # landed and disarmed
    snap = fleet.snapshot()
    assert not snap.armed.any() and (snap.q[:, 2] < 0.05).all()
    # the held formation, in truth: the last frames before LAND (hold 2 s)
    s = truth.samples
    t_land = next(x.t for x in s if "LAND" in x.mode)
    held = [x for x in s if t_land - 1.5 <= x.t < t_land and x.mode == ("GUIDED",) * N]
    assert len(held) > 10
    q = np.array([x.q for x in held])  # (T, n, 3) true
    nav = np.array([x.q_nav for x in held])  # the vehicles' EKF positions
    rmse = crlb_rmse(mission_layout().anchors, goals, 0.1)  # the NLS estimator's RMSE per slot
    err = np.linalg.norm(q - goals, axis=2)
    assert (err[-1] < 4.0 * rmse + 0.05).all(), (err[-1], rmse)  # each vehicle, at the end
    assert np.sqrt(np.mean(err**2)) < 2.0 * np.sqrt(np.mean(rmse**2)) + 0.05
    # the vehicles fly on the estimates, not on the truth: their EKF is off by about the RMSE
    ekf = np.sqrt(np.mean(np.sum((nav - q) ** 2, axis=2)))
    assert 0.5 * rmse.mean() < ekf < 2.5 * rmse.mean(), (ekf, rmse)
    # VISION_POSITION_ESTIMATE (vehicle time, in flight) at most at the rate the ranges came,
    # and never faster than the localization rate. One fix per broadcast when the station
    # keeps up; at x2.5 (FLIGHT_SCALE) six vehicles' broadcasts are 150 NLS estimates per wall
    # second, which a loaded machine may not make, and the station then estimates the newest
    # broadcast and drops the older ones (a stale fix is worse than none), so the rate falls
    # (measured at x5: 5.5-8.8 Hz at load 4-6; 10.0 Hz at x1, README).
    for got, sent in zip(fixes, ranges, strict=True):
        rate, source = rate_between(got, s[0].t, t_land), rate_between(sent, s[0].t, t_land)
        assert 9.0 <= source <= 11.0, source  # the simulated vehicles' 10 Hz ranges
        assert 3.0 <= rate <= 1.05 * source, (rate, source)
    # station side, mission time (wall x time_scale): lower when the simulation falls behind
    wsn = run.station["wsn"]
    assert wsn["estimator"] == "nls" and all(r > 3.0 for r in wsn["estimate_hz_achieved"])
    for sent, got in zip(wsn["estimates_sent"], fixes, strict=True):  # (counted after the
        assert len(got) >= sent - 2  # landing) all arrived, but maybe the last on their way
    # the run folder tells the truth about localization and keeps the estimates
    out = tmp_path / "flight"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["localization"] is True and "WSN" in metrics["source"]
    traj = np.load(out / "trajectory.npz")
    q_est = traj["channel.q_est"]
    assert q_est.shape == traj["q"].shape and np.isfinite(q_est).all()
    gap = np.sqrt(np.mean(np.sum((q_est - traj["q"]) ** 2, axis=2)))
    assert gap < 0.3  # the reported positions are the fed estimates (one fix behind at most)
    kinds = {m.get_type() for m in _tlog(run.tlog)}
    assert {"VISION_POSITION_ESTIMATE", "DEBUG_FLOAT_ARRAY"} <= kinds
    assert mf.takeoff_tolerance > 0.05


def mission_layout():
    return builtin_layout("paper-room")


def _tlog(path):
    back = mavutil.mavlink_connection(str(path))
    out = []
    while (m := back.recv_match()) is not None:
        out.append(m)
    back.close()
    return out


# --- refusals: one line, nothing armed ---------------------------------------------------
def _refused(fleets, tmp_path, match, n=3, station=None, localization=None, **fleet_kw):
    fleet, urls = wsn_fleet(fleets, n=n, **fleet_kw)
    mission = wsn_mission(urls, localization, **(station or {}))
    with pytest.raises(PreflightError, match=match) as err:
        fly_mission(mission, tmp_path / "refused", clock=fleet.clock)
    assert "\n" not in str(err.value)
    assert not fleet.snapshot().armed.any()
    return fleet


def test_refuses_a_vehicle_not_on_external_navigation(clock, fleets, tmp_path):
    """EK3_SRC1_POSXY 3 (GPS, ArduCopter's default): it would not fly on the estimates."""
    fleet = _refused(fleets, tmp_path, "EK3_SRC1_POSXY is 3, not 6")
    assert all(ap.params["EK3_SRC1_POSXY"] == 3 for ap in fleet.autopilots)  # left as it was


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [("EK3_SRC1_POSZ", 1, "EK3_SRC1_POSZ is 1, not 6"),
     ("VISO_TYPE", 0, r"VISO_TYPE is 0: set it to 1 on the vehicle and reboot it \(it takes "
      r"effect at boot\)$")],
    ids=["baro height", "no viso"],
)  # fmt: skip
def test_refuses_other_extnav_parameters(clock, fleets, tmp_path, name, value, match):
    params = {**EXTNAV, name: value}
    _refused(fleets, tmp_path, match, params=params)


def test_a_mission_may_not_set_viso_type():
    """VISO_TYPE takes effect at boot: written by the station it would not for this flight
    (the vehicle would drop every fix, and preflight would say "no position")."""
    from flocking.scenarios.schema import ScenarioError

    urls = [f"udpin:127.0.0.1:{14550 + i}" for i in range(N)]
    with pytest.raises(ScenarioError, match="VISO_TYPE.*only at boot.*reboot it"):
        wsn_mission(urls, set_params={"FS_GCS_ENABLE": 5, **EXTNAV})
    ok = wsn_mission(urls, set_params={"FS_GCS_ENABLE": 5, **EKF_SOURCES})
    # a mission built in code is refused by preflight, before any parameter is written
    from dataclasses import replace
    from types import SimpleNamespace

    from flocking.gcs.preflight import check_vehicle

    st = replace(ok.station, set_params={**ok.station.set_params, "VISO_TYPE": 1})
    with pytest.raises(PreflightError, match="VISO_TYPE: it takes effect only at boot"):
        check_vehicle(SimpleNamespace(sysid=1), replace(ok, station=st))


def test_the_builtin_mission_sets_only_what_takes_effect_live():
    from flocking.gcs.mission_file import load_mission

    st = load_mission("six-sitl-wsn").station
    assert st.set_params == {"FS_GCS_ENABLE": 5, **EKF_SOURCES}


def test_refuses_vehicles_sharing_a_link(clock, fleets, tmp_path):
    _refused(fleets, tmp_path, "share udpin:.*no target system", shared=True, params=EXTNAV)


def test_refuses_vehicles_without_ranges(clock, fleets, tmp_path):
    _refused(fleets, tmp_path, "sends no WSN ranges", wsn=False, params=EXTNAV)


def test_refuses_ranges_for_another_layout(clock, fleets, tmp_path):
    _refused(fleets, tmp_path, "ranges to 8 WSN nodes.*paper-room has 23", layout="box",
             params=EXTNAV)  # fmt: skip


def test_a_mission_with_localization_is_accepted_and_budgeted():
    from flocking.gcs.preflight import budgets
    from flocking.mavlink.wsn_ranges import message_size

    urls = [f"udpin:127.0.0.1:{14550 + i}" for i in range(N)]
    plain = budgets(wsn_mission(urls, {"enabled": False}), signed=False)[0].budget
    wsn = budgets(wsn_mission(urls), signed=False)[0].budget
    assert "VISION_POSITION_ESTIMATE" not in plain.per_message
    assert wsn.per_message["VISION_POSITION_ESTIMATE"] == 10.0 * 129  # covariance included
    assert wsn.per_message["DEBUG_FLOAT_ARRAY"] == 10.0 * message_size(23) == 1240.0
    assert wsn.total == pytest.approx(plain.total + 1290.0 + 1240.0)
