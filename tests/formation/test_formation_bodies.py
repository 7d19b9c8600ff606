"""Formation runs judged by the vehicles' bodies, and the metrics' values (issue 25): body
clearances, slots checked against the body and the law, the assignment loss on the truth, the
trajectory's counts, the last frame at the duration, null for metrics without a value, and
slot tables for any vehicle count."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.metrics import body_clearance, flight_metrics
from flocking.formation.run import run_formation
from flocking.formation.scenario import formation_from_dict
from flocking.formation.slots import FormationSpec, is_alpha_lattice, row_count, row_layers
from flocking.model.obstacles import Obstacles
from flocking.quad.params import IRIS, PRESETS
from flocking.scenarios.schema import ScenarioError

R = IRIS.body_radius


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_body_radius_is_the_arm_span_plus_a_propeller(name):
    p = PRESETS[name]
    arm = np.hypot(p.rotor_positions[:, 0], p.rotor_positions[:, 1]).max()
    assert p.body_radius == pytest.approx(arm + p.prop_radius)
    assert p.diameter == pytest.approx(2.0 * p.body_radius)


def _hover_metrics(q: np.ndarray, obstacles: Obstacles) -> dict:
    """Metrics of vehicles held at ``q`` (n, 3) for three frames."""
    frames = np.repeat(q[None], 3, axis=0)
    att = np.zeros((3, len(q), 4))
    att[..., 0] = 1.0
    return flight_metrics(
        np.arange(3) * 0.02, frames, np.zeros_like(frames), att, q, obstacles, IRIS.diameter, 0.1
    )


def test_a_body_touching_a_sphere_counts_as_inside_though_its_centre_is_out():
    sphere = Obstacles.from_lists(3, [([0.0, 0.0, 2.0], 1.0)])
    # centre 0.1 m off the surface: the body (radius 0.38 m) overlaps the sphere by 0.28 m
    q = np.array([[1.1, 0.0, 2.0], [0.0, 5.0, 2.0]])
    m = _hover_metrics(q, sphere)
    assert m["inside_steps"] == 3  # one vehicle, three frames
    assert m["centre_inside_steps"] == 0
    assert m["min_clearance"] == pytest.approx(0.1 - R)
    assert m["min_centre_clearance"] == pytest.approx(0.1)
    assert m["body_radius"] == pytest.approx(R)
    np.testing.assert_allclose(body_clearance(q, sphere, R), [0.1 - R, 4.0 - R])


def test_a_body_clear_of_the_sphere_is_not_inside():
    sphere = Obstacles.from_lists(3, [([0.0, 0.0, 2.0], 1.0)])
    m = _hover_metrics(np.array([[1.0 + R + 0.01, 0.0, 2.0], [0.0, 5.0, 2.0]]), sphere)
    assert m["inside_steps"] == 0 and m["min_clearance"] == pytest.approx(0.01)


def test_metrics_without_a_value_are_null():
    m = _hover_metrics(np.array([[0.0, 0.0, 2.0], [3.0, 0.0, 2.0]]), Obstacles.none(3))
    assert m["min_clearance"] is None and m["min_centre_clearance"] is None
    assert m["formation_rms_at_10s"] is None  # a 0.04 s flight has no value at 10 s
    lost = np.full((2, 3), np.nan)  # every vehicle in no formation
    frames = np.zeros((3, 2, 3)) + [[0.0, 0.0, 2.0], [3.0, 0.0, 2.0]]
    att = np.zeros((3, 2, 4))
    att[..., 0] = 1.0
    m = flight_metrics(np.arange(3) * 0.02, frames, frames * 0, att, lost, Obstacles.none(3),
                       IRIS.diameter, 0.1)  # fmt: skip
    assert m["formation_rms_final"] is None and m["time_to_formation"] is None


def test_every_vehicle_lost_gives_null_formation_metrics():
    lose = ", ".join(f"{{vehicle = {i}, at = 1.0}}" for i in range(6))
    r = run_formation(
        load_formation("formation-same-height", [f"faults.lose=[{lose}]", "simulation.duration=3"])
    )
    m = r.metrics
    assert sorted(m["lost"]) == list(range(6))
    assert m["formation_rms_final"] is None
    assert m["time_to_formation"] is None
    json.dumps(m, allow_nan=False)  # strict JSON: no NaN anywhere


def _near_slot(gap: float, law: str = "fmoa", safety: str = "on") -> dict:
    """formation-same-height with a 0.5 m sphere ``gap`` m beyond the front slot (5, 6, 2)."""
    d = load_formation("formation-same-height").to_dict()
    d["vehicles"]["region"] = [[1.0, 0.0, 1.0], [9.0, 2.0, 3.0]]
    d["obstacles"]["spheres"] = [{"center": [5.0, 6.0 + gap + 0.5, 2.0], "radius": 0.5}]
    d["guidance"]["law"] = law
    d["guidance"]["safety"] = safety
    return d


def test_a_slot_0_2_m_from_a_sphere_is_refused_naming_the_slot_and_the_sphere():
    with pytest.raises(ScenarioError) as exc:
        formation_from_dict(_near_slot(0.2), "near.toml")
    msg = str(exc.value)
    assert msg.startswith("near.toml: obstacles.spheres[0]: slot 0 ") and "\n" not in msg
    assert "d'" in msg  # what sets the distance


def test_the_slot_check_is_the_laws():
    # 0.45 m: beyond the body (0.38 m), inside FMOA's d' (0.58 m) and the safety layer's 0.53 m
    for law, safety in (("fmoa", "off"), ("olfati-saber", "off"), ("direct", "on")):
        with pytest.raises(ScenarioError, match="slot 0"):
            formation_from_dict(_near_slot(0.45, law, safety), "near.toml")
    for law in ("direct", "capt"):  # only the body counts for these without the safety layer
        formation_from_dict(_near_slot(0.45, law, "off"), "near.toml")
    with pytest.raises(ScenarioError, match="slot 0"):
        formation_from_dict(_near_slot(R - 0.01, "capt", "off"), "near.toml")
    formation_from_dict(_near_slot(0.7), "near.toml")  # beyond every clearance


def test_starts_and_slots_are_checked_against_the_bodies():
    d = _near_slot(1.0)
    d["vehicles"]["region"] = [
        [1.0, 0.0, 1.0],
        [9.0, 7.5 - 0.5 - R + 0.05, 3.0],
    ]  # centre out, body in
    with pytest.raises(ScenarioError, match=r"spheres\[0\]: overlaps vehicles.region"):
        formation_from_dict(d, "x.toml")
    d = load_formation("formation-same-height").to_dict()
    d["vehicles"]["min_separation"] = 0.7  # below the Iris diameter 0.77 m
    with pytest.raises(ScenarioError, match="vehicles.min_separation"):
        formation_from_dict(d, "x.toml")
    d = load_formation("formation-same-height").to_dict()
    d["formation"]["L"] = 0.5  # slots 0.58 m apart: below d_safe = 1.07 m
    with pytest.raises(ScenarioError, match="formation: slots 0 and 1 are"):
        formation_from_dict(d, "x.toml")


def test_the_command_refuses_an_unreachable_slot_with_one_line(tmp_path):
    from flocking.scenarios.toml_io import dumps

    path = tmp_path / "near.toml"
    path.write_text(dumps(_near_slot(0.2)))
    out = tmp_path / "run"
    bad = subprocess.run(
        [sys.executable, "-m", "flocking.cli", "formation", str(path), "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr.startswith("flocking: error: ") and bad.stderr.count("\n") == 1
    assert "slot 0" in bad.stderr and "obstacles.spheres[0]" in bad.stderr
    assert not out.exists()


@pytest.mark.parametrize("duration", [1.0, 10.0])
def test_the_last_frame_is_at_the_duration(duration):
    r = run_formation(
        load_formation("formation-same-height", [f"simulation.duration={duration:g}"])
    )
    assert r.trajectory.t[-1] == pytest.approx(duration)
    assert r.metrics["duration"] == pytest.approx(duration)
    assert r.log.t[-1] == pytest.approx(duration)
    assert (r.metrics["formation_rms_at_10s"] is None) == (duration < 10.0)


@pytest.mark.slow
def test_a_30_s_builtin_reports_its_rms_at_30_s():
    m = run_formation(load_formation("formation-same-height")).metrics
    assert m["duration"] == pytest.approx(30.0)
    assert m["formation_rms_at_30s"] == pytest.approx(m["formation_rms_final"])


def test_the_trajectory_counts_are_the_bodies_and_match_the_metrics(tmp_path):
    from flocking.formation.io import save_formation_run
    from flocking.runs.io import load_trajectory

    # direct flies past the sphere: bodies enter it
    r = run_formation(
        load_formation("formation-obstacle", ["guidance.law=direct", "simulation.duration=8"])
    )
    m, tr = r.metrics, r.trajectory
    assert m["inside_steps"] > 0, m["min_clearance"]  # the case this test is about
    save_formation_run(tmp_path, r, figures=False)
    z = load_trajectory(tmp_path / "trajectory.npz")
    assert int(z.inside_steps.sum()) == m["inside_steps"]
    assert float(z.min_clearance_steps.min()) == pytest.approx(m["min_clearance"])
    clear = body_clearance(tr.q, r.plan.obstacles, R)
    np.testing.assert_array_equal(z.inside_steps, (clear < 0).sum(axis=0))


def test_assignment_loss_compares_truth_with_truth_with_wsn_on():
    """With WSN positions the paper rule picks its slots from estimates: its loss is measured
    on the true starts (>= 1), its own loss on the estimates (>= 1) reported apart."""
    below_one_before = 0
    for seed in range(6):
        m = run_formation(
            load_formation(
                "formation-obstacle",
                ["localization.enabled=true", "simulation.duration=0.1"],
                seed,
            )
        ).metrics
        assert m["assignment_loss"] >= 1.0 - 1e-12
        assert m["assignment_loss_estimated"] >= 1.0 - 1e-12
        assert m["assignment_total_distance"] == pytest.approx(
            m["assignment_loss"] * m["assignment_optimal_total"]
        )
        # the old ratio: a total on the estimates over an optimum on the truth
        old = m["assignment_total_distance_estimated"] / m["assignment_optimal_total"]
        below_one_before += old < 1.0
    assert below_one_before >= 1  # the case this test is about


@settings(max_examples=60, deadline=None)
@given(count=st.integers(1, 150), table=st.sampled_from(["paper", "layers"]))
def test_any_count_gets_distinct_slots_on_the_lattice(count, table):
    spec = FormationSpec(table=table, count=count, H=0.05)
    s = spec.formation_slots()
    assert s.shape == (count, 3)
    layers = row_layers(count)
    m = row_count(count)
    sizes = np.bincount(layers)
    # full rows 1, 2, ..., m - 1, then what is left
    np.testing.assert_array_equal(sizes[:-1], np.arange(1, m))
    assert 1 <= sizes[-1] <= m
    if count > 1:
        xy = s[:, :2]
        assert pdist(xy).min() == pytest.approx(spec.L2 if table == "layers" else 4 * np.tan(
            spec.beta))  # fmt: skip
        if table == "paper":
            assert is_alpha_lattice(s)


def test_100_vehicles_get_100_distinct_slots_at_the_lattice_spacing():
    s = FormationSpec(count=100).slots()
    assert s.shape == (100, 3)
    assert len({tuple(np.round(x, 9)) for x in s}) == 100
    assert pdist(s).min() == pytest.approx(4 * np.tan(np.radians(30)))
    assert row_count(100) == 14 and np.bincount(row_layers(100))[-1] == 9


def test_100_vehicles_fly_from_the_command_line(tmp_path):
    out = tmp_path / "f100"
    cmd = [sys.executable, "-m", "flocking.cli", "formation", "formation-same-height",
           "--set", "vehicles.count=100",
           "--set", "vehicles.region=[[-10.0, -10.0, 1.0], [20.0, 0.0, 3.0]]",
           "--set", "simulation.duration=1", "--no-plot", "--out", str(out)]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["vehicles"] == 100 and m["collision_steps"] == 0


def test_the_success_rule_is_the_bodies():
    """``direct`` passes the sphere with its centres out and its bodies in (issue 25: success
    1.0 when the centres were judged): the compare row is formed but not safe."""
    from flocking.formation.compare import formation_row, formation_task

    s = load_formation("formation-obstacle", ["guidance.law=direct", "simulation.duration=14"])
    row = formation_row(formation_task(s.to_dict(), "formation-obstacle", "x").payload)
    assert row["centre_inside_steps"] == 0 and row["min_centre_clearance"] > 0  # centres out
    assert row["inside_steps"] > 0 and row["min_clearance"] < 0  # bodies in
    assert row["formed"] and row["collision_steps"] == 0  # so only the bodies decide
    assert not row["safe"] and not row["success"]


def test_the_lost_sphere_clearance_is_the_bodies():
    """Vehicle 0's centre 0.1 m outside the lost vehicle 1's sphere: its body is inside it."""
    from flocking.formation.mission import MissionLog

    k = 4
    t = np.arange(k) * 0.05
    q = np.zeros((k, 2, 3)) + [[1.1, 0.0, 2.0], [0.0, 0.0, 2.0]]
    radius = np.full((k, 2), np.nan)
    radius[:, 1] = 1.0
    log = MissionLog(
        t=t, q=q, goals=np.full((2, 3), np.nan), labels=None, assignment=None, t_start=0.0,
        t_reached=None, lost=(1,), lost_at=(0.0,), lost_radius=radius, body_radius=R,
    )  # fmt: skip
    m = log.loss_metrics(t, q, 0.1)
    assert m["lost_sphere_min_clearance"] == pytest.approx(0.1 - R)
    assert m["lost_sphere_inside_steps"] == k
    q[:, 0, 0] = 1.0 + R + 0.01  # the body 1 cm clear
    m = log.loss_metrics(t, q, 0.1)
    assert m["lost_sphere_min_clearance"] == pytest.approx(0.01)
    assert m["lost_sphere_inside_steps"] == 0
