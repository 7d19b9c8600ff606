"""The closed loop of issue 19: the guidance avoids only what the cameras report, judged on the
true spheres; the `formation-camera` scenario's parameters make the detector's range and the
law's reach meet; `[perception]` through the formation scenario and the command line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flocking.formation.builtin_scenarios import builtin_formations, load_formation
from flocking.formation.mission import fly_formation
from flocking.formation.model_fleet import ModelFleet
from flocking.formation.run import run_formation, start_positions
from flocking.formation.scenario import formation_from_dict
from flocking.formation.scenario_plan import mission_plan
from flocking.model.obstacles import Obstacles
from flocking.quad.fleet import QuadFleet
from flocking.quad.params import preset
from flocking.scenarios.schema import ScenarioError

#: One vehicle-sized problem: three Iris, one sphere on the middle one's straight path.
SMALL = {
    "name": "camera-small",
    "seed": 3,
    "formation": {"table": "paper", "L": 2.0, "centre": [7.5, 4.0, 0.0], "heading_deg": 0.0},
    "vehicles": {"count": 3, "region": [[0.8, 2.0, 1.8], [1.2, 6.0, 2.2]]},
    "guidance": {"law": "fmoa", "max_speed": 1.0},
    "obstacles": {"spheres": [{"center": [4.2, 4.0, 2.0], "radius": 0.5}]},
    "simulation": {"duration": 9.0},
}


class StubCameras:
    """Cameras that report a fixed list (what a detector would), and count their frames."""

    def __init__(self, spec, reported: Obstacles) -> None:
        self.spec = spec
        self.reported = reported
        self.frames = 0
        self.rng = np.random.default_rng(0)

    def capture(self, t, q_true, att, q_est, vel, p_true, active=None) -> None:
        self.frames += 1

    def obstacles(self) -> Obstacles:
        return self.reported


def fly_with(scenario, reported: Obstacles | None):
    """Fly ``scenario`` with the guidance told ``reported`` by the cameras (None: known
    obstacles, no camera); the true body clearances of the flight."""
    from flocking.formation.metrics import vehicle_obstacle_counts
    from flocking.perception.camera import CameraSpec

    rng = np.random.default_rng(scenario.seed)
    starts = start_positions(scenario, rng)
    params = preset(scenario.vehicles.preset)
    quads = QuadFleet(params)
    cams = None if reported is None else StubCameras(CameraSpec(fps=10.0), reported)
    fleet = ModelFleet(quads, quads.hover(starts), None, 0.0, rng, 50, (), cams)
    plan = mission_plan(scenario)
    if reported is None:
        from dataclasses import replace

        plan = replace(plan, perceive=False)
    fly_formation(fleet, plan)
    q = fleet.record.arrays()["q"]
    clearance, inside = vehicle_obstacle_counts(q, plan.obstacles, params.body_radius)
    return clearance, inside, cams


def test_the_guidance_avoids_what_the_cameras_report_and_nothing_else():
    scen = formation_from_dict({**SMALL, "perception": {"camera": "on"}}, "small")
    truth = mission_plan(scen).obstacles
    clear_seen, inside_seen, cams = fly_with(scen, truth)
    _, inside_blind, _ = fly_with(scen, Obstacles.none(3))
    # told nothing, some vehicle flies into the true sphere; told it, none does
    assert inside_blind.sum() > 0
    assert inside_seen.sum() == 0 and clear_seen.min() > 0
    # frames at the camera rate: 10 fps over the 9 s mission (from t = 0, both ends in)
    assert cams.frames == pytest.approx(10 * 9 + 1, abs=2)


def test_without_cameras_the_same_scenario_knows_its_obstacles():
    scen = formation_from_dict(SMALL, "small")
    clearance, inside, _ = fly_with(scen, None)
    assert inside.sum() == 0 and clearance.min() > 0


def test_a_camera_at_the_scenario_speed_confirms_the_sphere_before_the_law_must_react():
    """Head-on at the `formation-camera` speed: the first confirmed detection's true surface
    range exceeds what the law needs (its margin ``r_safe``, the body, the perception margin,
    the braking distance and the confirmation's latency at that speed) and lies within the
    law's obstacle reach, so FMOA turns on it at once (docs/perception.md, "closed loop")."""
    pytest.importorskip("cv2")
    from flocking.perception.detector import SphereDetector
    from flocking.perception.render import Renderer
    from flocking.perception.scene import Scene
    from flocking.perception.tracker import SphereTracker, detect_and_track

    scen = load_formation("formation-camera")
    plan = mission_plan(scen)
    v = scen.guidance.max_speed
    (c, radius) = scen.spheres[0]
    c = np.array(c)
    spec = scen.perception.spec
    scene = Scene.room(spheres=[(tuple(c), radius)])
    ren, det = Renderer(spec, scene), SphereDetector(spec, scene.planes_only())
    trk = SphereTracker(spec)
    rng = np.random.default_rng(1)
    start = c - np.array([4.5, 0.0, 0.0])
    level = np.array([1.0, 0.0, 0.0, 0.0])
    vel = np.array([v, 0.0, 0.0])
    first = None
    for k in range(int(4.0 * spec.fps)):
        t = k / spec.fps
        p = start + vel * t
        fr = ren.render(t, p, level, rng)
        _, conf = detect_and_track(det, trk, t, fr.image, p, level, vel)
        if any(np.linalg.norm(tr.center - c) < max(0.6, radius) for tr in conf):
            first = float(np.linalg.norm(p - c) - radius)
            break
    assert first is not None, "never confirmed"
    r_safe = plan.law_params["r_safe"]
    latency = 3.0 / spec.fps + 0.1  # three frames to confirm, and 100 ms of video delay
    margin = scen.perception.margin  # the guidance keeps r_safe from the grown sphere
    need = plan.body_radius + r_safe + margin + v**2 / (2 * scen.guidance.max_accel)
    need += v * latency
    assert first > need, (first, need)
    from flocking.formation.guidance import formation_law
    from flocking.formation.slots import nearest_spacing

    law = formation_law("fmoa", nearest_spacing(plan.slots), True, plan.law_params)
    reach = law.params.r + r_safe  # FMOA's redirect: danger-sphere distance <= r
    assert first <= reach + 1e-9 or math.isclose(first, reach)


def test_formation_camera_is_built_in_with_two_spheres_and_the_camera_on():
    assert "formation-camera" in builtin_formations()
    s = load_formation("formation-camera")
    assert s.perception.camera == "on" and len(s.spheres) >= 2
    assert mission_plan(s).perceive


def test_perception_is_set_from_the_command_line_and_round_trips():
    s = load_formation("formation-obstacle", ["perception.camera=on", "perception.delay=0.1"])
    assert s.perception.camera == "on" and s.perception.delay == 0.1
    again = formation_from_dict(s.to_dict(), "again")
    assert again == s
    assert load_formation("formation-obstacle").perception.camera == "off"


@pytest.mark.parametrize(
    ("item", "key"),
    [
        ("perception.width=0", "perception.width"),
        ("perception.height=-4", "perception.height"),
        ("perception.hfov_deg=180", "perception.hfov_deg"),
        ("perception.fps=0", "perception.fps"),
        ("perception.noise_sigma=-1", "perception.noise_sigma"),
        ("perception.delay=-0.1", "perception.delay"),
    ],
)
def test_bad_camera_values_in_a_formation_are_one_line(item, key):
    with pytest.raises(ScenarioError) as exc:
        load_formation("formation-obstacle", [item])
    msg = str(exc.value)
    assert "\n" not in msg and key in msg, msg


def test_a_camera_with_capt_is_refused():
    with pytest.raises(ScenarioError, match="perception.camera"):
        load_formation("formation-camera", ["guidance.law=capt"])


@pytest.mark.slow
def test_real_cameras_close_the_loop_and_keep_every_body_clear_of_the_true_sphere():
    """Three cameras at 30 fps, the detectors and trackers in the loop (about 30 s of CPU)."""
    pytest.importorskip("cv2")
    r = run_formation(formation_from_dict({**SMALL, "perception": {"camera": "on"}}, "small"))
    m = r.metrics
    assert m["inside_steps"] == 0 and m["min_clearance"] > 0, m
    assert m["perception_spheres_detected"] == 1
    assert m["perception_frames"] > 0 and m["perception_warning_pairs"] > 0
    assert r.perception is not None and r.perception.last_estimates()
