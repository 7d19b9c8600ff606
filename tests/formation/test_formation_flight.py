"""Formation flights of simulated quadrotors, as the paper's Sec. 5.3 describes them: the numbers
a researcher would check (issue 11's "done when"), the scenario format, and the command."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flocking.formation.builtin_scenarios import builtin_formations, load_formation
from flocking.formation.metrics import formation_rms_series
from flocking.formation.run import run_formation
from flocking.formation.scenario import formation_from_dict
from flocking.scenarios.schema import ScenarioError

SEEDS = range(5)


def rms_at(result, t_mark: float) -> float:
    tr = result.trajectory
    rms = formation_rms_series(tr.q, result.log.goals)
    return float(rms[np.searchsorted(tr.t, t_mark)])


def max_rms_after(result, t_mark: float) -> float:
    tr = result.trajectory
    rms = formation_rms_series(tr.q, result.log.goals)
    return float(rms[tr.t >= t_mark].max())


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_direct_guidance_reaches_the_paper_formation(seed):
    r = run_formation(
        load_formation(
            "formation-same-height", ["guidance.law=direct", "simulation.duration=25"], seed
        )
    )
    assert max_rms_after(r, 10.0) < 0.1
    assert max_rms_after(r, 20.0) < 0.01
    assert r.metrics["collision_steps"] == 0, r.metrics["min_separation"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_fmoa_flies_round_the_obstacle_into_formation(seed):
    r = run_formation(load_formation("formation-obstacle", ["simulation.duration=30"], seed))
    assert rms_at(r, 30.0 - 0.05) < 0.15
    assert r.metrics["inside_steps"] == 0
    assert r.metrics["collision_steps"] == 0
    # the obstacle is in the way: some vehicle came within 1 m of its surface
    assert r.metrics["min_clearance"] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_with_wsn_positions_the_formation_is_as_good_as_the_estimates(seed):
    r = run_formation(
        load_formation(
            "formation-obstacle",
            ["localization.enabled=true", "localization.sigma=0.1", "simulation.duration=30"],
            seed,
        )
    )
    m = r.metrics
    assert 0.02 < m["localization_rmse"] < 0.3
    assert m["formation_rms_final"] < 2.0 * m["localization_rmse"]
    assert m["inside_steps"] == 0 and m["collision_steps"] == 0
    # the mission saw estimates, not the truth
    tr = r.trajectory
    assert not np.allclose(tr.channels["q_est"][-1], tr.q[-1], atol=1e-3)


@pytest.mark.slow
def test_the_layered_formation_flies_to_its_three_heights():
    r = run_formation(load_formation("formation-layers"))
    final_z = np.sort(r.trajectory.q[-1, :, 2])
    np.testing.assert_allclose(final_z, [1.5, 1.5, 1.5, 2.0, 2.0, 2.5], atol=0.02)
    assert r.metrics["collision_steps"] == 0


def test_capt_flies_straight_synchronised_lines():
    r = run_formation(load_formation("formation-same-height", ["guidance.law=capt"], 1))
    assert r.metrics["formation_rms_final"] < 0.02
    assert r.metrics["assignment_objective"] == "sumsq"


def test_a_short_fmoa_flight_records_what_a_user_reads():
    r = run_formation(load_formation("formation-same-height", ["simulation.duration=2"]))
    tr, m = r.trajectory, r.metrics
    n = 6
    assert tr.q.shape[1:] == (n, 3) and tr.channels["goal_q"].shape == tr.q.shape
    assert tr.channels["att"].shape[1:] == (n, 4) and tr.channels["rotor"].shape[1:] == (n, 4)
    assert len(m["path_length"]) == n
    assert m["path_length_total"] == pytest.approx(sum(m["path_length"]))
    for key in ("formation_rms_final", "min_separation", "max_tilt_deg", "assignment_value"):
        assert np.isfinite(m[key])
    # the paper's rule is never better than the optimum it is compared with
    assert m["assignment_objective"] == "paper"
    assert m["assignment_loss"] >= 1.0 - 1e-12
    assert m["assignment_total_distance"] == pytest.approx(
        m["assignment_loss"] * m["assignment_optimal_total"]
    )


BAD = [
    ({"vehicles": {"count": 0}}, "vehicles.count"),
    ({"vehicles": {"preset": "concorde"}}, "vehicles.preset"),
    ({"vehicles": {"region": [[0, 0, 0], [5, 5, 2]]}}, "vehicles.region"),
    ({"guidance": {"law": "teleport"}}, "guidance.law"),
    ({"guidance": {"params": {"c1_gamma": -1.0}}}, "guidance.params"),
    ({"guidance": {"params": {"warp": 1.0}}}, "guidance.params.warp"),
    ({"assignment": {"objective": "random"}}, "assignment.objective"),
    ({"localization": {"layout": "floor-2d"}}, "localization.layout"),
    ({"formation": {"table": "circle"}}, "formation.table"),
    ({"formation": {"beta_deg": 95.0}}, "formation.beta"),
    ({"obstacles": {"spheres": [{"center": [5.0, 6.0, 2.0], "radius": 1.0}]}}, "spheres[0]"),
    ({"simulation": {"monitor_hz": 7}}, "simulation.monitor_hz"),
    ({"simulation": {"duration": 0.001}}, "simulation.duration"),
    ({"colour": "red"}, "colour"),
]


@pytest.mark.parametrize(("raw", "key"), BAD)
def test_bad_formation_scenarios_get_one_line_naming_the_key(raw, key):
    with pytest.raises(ScenarioError) as exc:
        formation_from_dict(raw, "bad.toml")
    msg = str(exc.value)
    assert msg.startswith("bad.toml: ") and key in msg and "\n" not in msg


@pytest.mark.parametrize("name", builtin_formations())
def test_builtins_round_trip_through_their_resolved_form(name):
    s = load_formation(name)
    assert formation_from_dict(s.to_dict(), "again") == s


def test_the_command_writes_a_run_folder_and_refuses_bad_input(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "flocking.cli", "formation", "formation-same-height"]
    ok = subprocess.run(
        [*cmd, "--set", "simulation.duration=1", "--out", str(out)], capture_output=True, text=True
    )
    assert ok.returncode == 0, ok.stderr
    for name in ("scenario.toml", "trajectory.npz", "metrics.json", "flight.png", "complete.json"):
        assert (out / name).is_file()
    again = load_formation(str(out / "scenario.toml"))
    assert again.simulation.duration == 1.0
    gif = subprocess.run(
        [sys.executable, "-m", "flocking.cli", "animate", str(out), "--out", str(out / "a.gif"),
         "--fps", "5"], capture_output=True, text=True,
    )  # fmt: skip
    assert gif.returncode == 0, gif.stderr
    assert (out / "a.gif").stat().st_size > 1000
    bad = subprocess.run(
        [*cmd, "--set", "guidance.law=warp", "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "guidance.law" in bad.stderr
    assert not (tmp_path / "x").exists()
