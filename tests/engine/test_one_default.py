"""One default, once: the scenario file, the API and the settle test read the same settings."""

from __future__ import annotations

from dataclasses import fields

import pytest

from flocking.engine.simulation import SimConfig
from flocking.model.settle import SettleRule
from flocking.scenarios import build_run, load_scenario, scenario_from_dict
from flocking.scenarios.schema import SimulationSpec, StopSpec


def test_simulation_spec_defaults_are_simconfig_defaults():
    spec, cfg = SimulationSpec(), SimConfig()
    for name in ("dt", "duration", "record_every"):
        assert getattr(spec, name) == getattr(cfg, name)


def test_stop_spec_is_the_settle_rule():
    stop = StopSpec()
    assert isinstance(stop, SettleRule)
    assert stop.rule == SettleRule()
    assert {f.name for f in fields(StopSpec)} == {f.name for f in fields(SettleRule)} | {
        "when_settled"
    }


def test_a_bare_file_runs_with_the_api_defaults():
    scen = scenario_from_dict({"agents": {"count": 5}}, "bare")
    cfg = build_run(scen).config
    default = SimConfig()
    for name in ("dt", "duration", "record_every", "stop_when_settled"):
        assert getattr(cfg, name) == getattr(default, name)
    assert cfg.settle == SettleRule(d=scen.params["d"], r=scen.params["r"])


@pytest.mark.parametrize("algorithm", ["fmoa", "olfati-saber"])
def test_set_delta_d_moves_the_settle_test_too(algorithm):
    scen = load_scenario("paper", ["delta_d=2", "delta_v=0.25"], algorithm=algorithm)
    rule = build_run(scen).config.settle
    assert (rule.delta_d, rule.delta_v) == (2.0, 0.25)
    if algorithm == "fmoa":
        assert (scen.params["delta_d"], scen.params["delta_v"]) == (2.0, 0.25)


def test_an_explicit_stop_tolerance_wins():
    scen = load_scenario("paper", ["delta_d=2", "stop.delta_d=1.5"])
    assert scen.params["delta_d"] == 2.0
    assert build_run(scen).config.settle.delta_d == 1.5


def test_settle_rule_follows_the_lattice_distance():
    scen = load_scenario("paper", ["d=6", "r=8"])
    rule = build_run(scen).config.settle
    assert (rule.d, rule.r) == (6.0, 8.0)


def test_resolved_scenario_round_trips():
    scen = load_scenario("door", ["delta_d=2"])
    again = scenario_from_dict(scen.to_dict(), "again")
    assert again == scen


def test_stop_table_refuses_d():
    from flocking.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match="stop.d"):
        scenario_from_dict({"stop": {"d": 3.0}}, "x")


def test_the_safety_filter_default_is_the_engines():
    from flocking.engine.safety import D_SAFE, SafetyFilter

    assert SafetyFilter().d_safe == D_SAFE == SimConfig().d_safe
