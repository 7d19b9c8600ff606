"""The station's run folder after a loss with WSN localization on: what the vehicles still in
the formation did, in strict JSON (a lost vehicle's slot is NaN in the mission log)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from test_station_wsn import wsn_mission

from flocking.formation.assignment import assign
from flocking.formation.io import save_formation_run
from flocking.formation.mission import MissionLog
from flocking.gcs.mavlink_fleet import FlightFrames
from flocking.gcs.station import _result, final_rms, station_plan
from mavtest import free_udp_port  # noqa: F401 (skips this module without pymavlink)


def _refuse(token):
    raise ValueError(f"not strict JSON: {token}")


def _flown_with_a_loss(n=6, lost=2, frames=40):
    """Frames and a mission log as after a "hold" loss of vehicle ``lost`` half-way."""
    urls = [f"udpin:127.0.0.1:{14550 + i}" for i in range(n)]
    mission = wsn_mission(urls)
    plan = station_plan(mission)
    rng = np.random.default_rng(3)
    q0 = plan.slots + rng.uniform(-2.0, 2.0, plan.slots.shape)
    chosen = assign(q0, plan.slots, "paper")
    goals = chosen.goals(plan.slots)
    t = np.linspace(0.0, 4.0, frames)
    w = (t / t[-1])[:, None, None]
    q = (1.0 - w) * q0 + w * (goals + 0.05)  # (T, n, 3): flown to 5 cm off each axis
    q_est = q + rng.normal(0.0, 0.02, q.shape)
    after = goals.copy()
    after[lost] = np.nan  # in no formation from the loss on
    rec = FlightFrames()
    for k in range(frames):
        rec.t.append(t[k])
        rec.q.append(q[k])
        rec.p.append(np.zeros((n, 3)))
        rec.att.append(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
        rec.ok.append(np.arange(n) != lost if t[k] >= 2.0 else np.ones(n, bool))
        rec.q_est.append(q_est[k])
    log = MissionLog(
        t=t, q=q_est, goals=after, labels=None, assignment=chosen, t_start=0.0, t_reached=None,
        lost=(lost,), lost_at=(2.0,), goal_changes=((0.0, goals), (2.0, after)),
    )  # fmt: skip
    return mission, plan, log, SimpleNamespace(frames=rec), q_est[-1], goals


def test_the_estimated_final_rms_counts_the_vehicles_still_in_formation(tmp_path):
    mission, plan, log, fleet, q_last, goals = _flown_with_a_loss()
    result = _result(mission, plan, log, fleet)
    got = result.metrics["formation_rms_final_estimated"]
    keep = np.arange(6) != 2
    want = np.sqrt(np.mean(np.sum((q_last[keep] - goals[keep]) ** 2, axis=1)))
    assert got == pytest.approx(want) and 0.05 < got < 0.2
    # nothing NaN or infinite on its way to metrics.json, nor in the file
    json.dumps(result.metrics, allow_nan=False, default=lambda x: x.item())
    save_formation_run(tmp_path, result, figures=False)
    text = (tmp_path / "metrics.json").read_text()
    metrics = json.loads(text, parse_constant=_refuse)
    assert metrics["formation_rms_final_estimated"] == pytest.approx(want)
    assert metrics["lost"] == [2]


def test_no_vehicle_left_is_no_number():
    q = np.ones((3, 3))
    goals = np.full((3, 3), np.nan)
    assert final_rms(q, goals) is None
    goals[1] = [1.0, 1.0, 2.0]
    assert final_rms(q, goals) == pytest.approx(1.0)


def test_the_cli_prints_strict_json_whatever_the_metrics_hold(monkeypatch, tmp_path, capsys):
    """`flocking gcs` prints the headline metrics as JSON: a NaN among them (a metric of a
    flight that gave none) is printed null, not as the non-JSON token NaN."""
    import argparse

    import flocking.gcs.station as station
    from flocking.gcs import cli as gcs_cli

    metrics = {"time_to_formation": float("nan"), "formation_rms_final": np.float64(0.05)}
    metrics["formation_rms_final_estimated"] = float("inf")
    done = SimpleNamespace(
        result=SimpleNamespace(metrics=metrics),
        station={"setpoint_hz_achieved": 10.0, "lost": [], "wsn": {"estimate_hz_achieved": []}},
    )
    monkeypatch.setattr(station, "fly_mission", lambda mission, out, **kw: done)
    parser = argparse.ArgumentParser(prog="flocking")
    gcs_cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["gcs", "six-sitl-wsn", "--out", str(tmp_path / "out")])
    assert args.func(args) == 0
    shown = json.loads(capsys.readouterr().out, parse_constant=_refuse)
    assert shown["time_to_formation"] is None and shown["formation_rms_final"] == 0.05
    assert shown["formation_rms_final_estimated"] is None
