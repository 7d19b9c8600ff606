"""One default, once (station): the ``[station]`` table's settings that the mission plan also
has are the plan's, except where the station's policy differs by design."""

from __future__ import annotations

import ast
import inspect
from dataclasses import fields

from flocking.formation.plan import MissionPlan
from flocking.gcs import mission_file
from flocking.gcs.mission_file import StationConfig

# the station's own, and why: it lands the vehicles itself after the mission (the plan it
# flies has land=False); after a loss it holds loss_hold seconds and lands (the simulator's
# plan holds to the end of duration: None); its takeoff altitude is one number for all
OWN = {"land", "loss_hold", "takeoff_altitude"}


def test_shared_settings_are_the_plans():
    plan = {f.name: f.default for f in fields(MissionPlan)}
    shared = {f.name for f in fields(StationConfig)} & set(plan)
    assert shared - OWN == {"on_loss", "hold"}
    station = StationConfig()
    for name in shared - OWN:
        assert getattr(station, name) == plan[name], name


def test_shared_settings_are_not_written_again():
    tree = ast.parse(inspect.getsource(mission_file))
    (node,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "StationConfig"]
    written = {s.target.id: s.value for s in node.body if isinstance(s, ast.AnnAssign)}
    for name in ("on_loss", "hold"):
        assert not isinstance(written[name], ast.Constant), name


def test_the_station_plan_takes_the_station_settings():
    from flocking.gcs.station import station_plan

    mission = mission_file.load_mission(mission_file.builtin_missions()[0])
    plan = station_plan(mission)
    st = mission.station
    assert (plan.on_loss, plan.hold, plan.loss_hold) == (st.on_loss, st.hold, st.loss_hold)
    assert plan.land is False
