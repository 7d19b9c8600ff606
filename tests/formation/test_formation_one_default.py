"""One default, once (formation): the scenario's tables, the mission plan and the guidance read
the same numbers, and only one of them writes each down."""

from __future__ import annotations

import ast
import inspect
from dataclasses import fields

import pytest

from flocking.formation import guidance, scenario
from flocking.formation.guidance import LawGuidance
from flocking.formation.plan import MissionPlan
from flocking.formation.scenario import (
    FaultsTable,
    GuidanceTable,
    SimulationTable,
    formation_from_dict,
)
from flocking.formation.scenario_plan import mission_plan

# table field -> the plan field it becomes (formation/scenario_plan.py)
SHARED = [
    (GuidanceTable, "law", "guidance"),
    (GuidanceTable, "rate", "guidance_hz"),
    (GuidanceTable, "max_speed", "max_speed"),
    (GuidanceTable, "max_accel", "max_accel"),
    (GuidanceTable, "leash", "leash"),
    (SimulationTable, "duration", "duration"),
    (SimulationTable, "tolerance", "tolerance"),
    (FaultsTable, "on_loss", "on_loss"),
]


def _plan_default(name: str):
    return {f.name: f.default for f in fields(MissionPlan)}[name]


def class_defaults(module, cls: str) -> dict[str, ast.expr]:
    """The default expressions written in class ``cls`` of ``module``'s source."""
    tree = ast.parse(inspect.getsource(module))
    (node,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls]
    return {
        s.target.id: s.value
        for s in node.body
        if isinstance(s, ast.AnnAssign) and isinstance(s.target, ast.Name) and s.value is not None
    }


@pytest.mark.parametrize(("table", "name", "plan_name"), SHARED)
def test_table_defaults_are_the_plans(table, name, plan_name):
    assert getattr(table(), name) == _plan_default(plan_name)


@pytest.mark.parametrize(("table", "name", "plan_name"), SHARED)
def test_table_defaults_are_not_written_again(table, name, plan_name):
    """The table names the plan's default instead of writing a number of its own."""
    expr = class_defaults(scenario, table.__name__)[name]
    assert not isinstance(expr, ast.Constant), f"{table.__name__}.{name} = {ast.unparse(expr)}"


def test_the_plan_takes_the_guidance_limits_from_the_guidance():
    written = class_defaults(inspect.getmodule(MissionPlan), "MissionPlan")
    for name in ("max_speed", "max_accel", "leash"):
        assert not isinstance(written[name], ast.Constant), name
    sig = inspect.signature(LawGuidance)
    assert sig.parameters["max_speed"].default == MissionPlan.max_speed == guidance.MAX_SPEED
    assert sig.parameters["leash"].default == MissionPlan.leash == guidance.LEASH
    assert MissionPlan.max_accel == guidance.MAX_ACCEL


def test_a_bare_file_flies_the_plan_defaults():
    plan = mission_plan(formation_from_dict({}, "bare"))
    default = MissionPlan(plan.slots, plan.layers)
    for name in (p for _, _, p in SHARED):
        assert getattr(plan, name) == getattr(default, name), name
    assert plan.assignment == default.assignment


def test_safety_off_is_none_in_the_plan():
    off = mission_plan(formation_from_dict({"guidance": {"safety": "off"}}, "off"))
    assert off.d_safe is None
    on = mission_plan(formation_from_dict({"guidance": {"d_safe": 1.25}}, "on"))
    assert on.d_safe == 1.25
    auto = mission_plan(formation_from_dict({}, "auto"))
    assert auto.d_safe is not None and auto.d_safe > 0
