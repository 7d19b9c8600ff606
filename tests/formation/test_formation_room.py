"""`[room] layout`: the guidance keeps the vehicles below the room's ceiling and above its floor
(issue 19: in `formation-camera` the vehicles that start high climbed through the rendered
room's 3 m ceiling, where a camera sees nothing). `formation-camera` flies without it (with
the cameras the room broke the closed loop: docs/perception.md), so these turn it on."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.guidance import LawGuidance, formation_law
from flocking.formation.room import room_box, room_clearance, room_walls, with_walls
from flocking.formation.run import run_formation
from flocking.formation.scenario import formation_from_dict
from flocking.formation.scenario_plan import mission_plan
from flocking.model.obstacles import Obstacles
from flocking.scenarios.schema import ScenarioError

ROOM = ["room.layout=paper-room"]
KNOWN = ["perception.camera=off", *ROOM]  # formation-camera, the spheres given to the guidance
CEILING = 3.0  # [m] the paper room's (perception.scene.Scene.room)


def highest_body_top(result) -> float:
    """The highest point [m] any vehicle's body reached (centre z + body radius)."""
    return float(result.trajectory.q[..., 2].max()) + result.plan.body_radius


def test_formation_camera_with_known_spheres_stays_below_the_ceiling():
    r = run_formation(load_formation("formation-camera", KNOWN))
    assert r.metrics["room"] == "paper-room"
    assert highest_body_top(r) <= CEILING, highest_body_top(r)
    assert r.metrics["room_min_clearance"] >= 0.0
    # and it still avoids the spheres and forms
    assert r.metrics["inside_steps"] == 0 and r.metrics["collision_steps"] == 0
    assert r.metrics["formation_rms_final"] < 0.1


def test_without_the_room_the_same_flight_climbs_through_the_ceiling():
    """The check above can fail: the flight without the room crosses the ceiling."""
    r = run_formation(load_formation("formation-camera", ["perception.camera=off"]))
    assert r.metrics["room"] == "none" and r.metrics["room_min_clearance"] is None
    assert highest_body_top(r) > CEILING


@pytest.mark.slow
def test_formation_camera_with_cameras_stays_below_the_ceiling():
    """The closed loop with six real cameras (about a minute of CPU). Only the ceiling is
    checked: with the room, the cameras' loop put bodies inside the true spheres in 7 of 14
    runs (docs/results/perception-loop-room.md), which is why formation-camera flies without
    it (docs/perception.md)."""
    pytest.importorskip("cv2")
    r = run_formation(load_formation("formation-camera", ROOM))
    assert highest_body_top(r) <= CEILING, highest_body_top(r)
    assert r.metrics["room_min_clearance"] >= 0.0


def test_the_room_is_the_cameras_box_and_reaches_the_guidance_as_two_walls():
    from flocking.perception.scene import Scene

    lo, hi = room_box("paper-room")
    scene = Scene.room()
    assert np.array_equal(lo, scene.plane_points[0]) and np.array_equal(hi, scene.plane_points[1])
    assert hi[2] == CEILING and room_box("none") is None
    walls = room_walls("paper-room")
    assert walls.n_walls == 2 and walls.n_spheres == 0
    # normals into the room: clearance positive inside, negative above the ceiling
    assert room_clearance(np.array([[5.0, 4.0, 1.0]]), walls, 0.0) == pytest.approx(1.0)
    assert room_clearance(np.array([[5.0, 4.0, 3.2]]), walls, 0.0) == pytest.approx(-0.2)
    plan = mission_plan(load_formation("formation-camera", ROOM))
    assert plan.room.same_as(walls) and plan.obstacles.n_walls == 0  # judged on spheres only
    assert mission_plan(load_formation("formation-camera")).room.n_walls == 0


def test_the_guidance_adds_the_room_to_whatever_obstacles_it_is_given():
    """The cameras report spheres only: the room's walls stay with every update."""
    law = formation_law("fmoa", 2.0, True, {"d_prime": 0.58, "r_safe": 0.58})
    goals = np.array([[5.0, 4.0, 2.0], [5.0, 6.0, 2.0]])
    walls = room_walls("paper-room")
    g = LawGuidance(law, goals, Obstacles.none(3), 0.02, room=walls)
    assert g.world.obstacles.n_walls == 2
    seen = Obstacles.from_lists(3, [([3.0, 4.0, 2.0], 0.5)])
    g.set_obstacles(seen)
    assert g.world.obstacles.same_as(with_walls(seen, walls))
    free = LawGuidance(law, goals, seen, 0.02)
    assert free.world.obstacles.n_walls == 0


def test_a_reference_pushed_at_the_ceiling_is_held_below_it_by_the_safety_distance():
    """A vehicle whose slot is above the ceiling: the guidance holds its reference the safety
    layer's d_safe / 2 below the ceiling, as it would from an obstacle."""
    law = formation_law("direct", 2.0, True)
    d_safe = 1.068
    goal = np.array([[5.0, 4.0, 4.0]])
    g = LawGuidance(law, goal, Obstacles.none(3), 0.02, 1.0, 0.5, 3.0, d_safe,
                    room=room_walls("paper-room"))  # fmt: skip
    q, p = np.array([[5.0, 4.0, 2.0]]), np.zeros((1, 3))
    top = 0.0
    for k in range(400):
        sp, _ = g.setpoints(k * 0.02, q, p)
        q, p = sp.position, sp.velocity  # the vehicle on its reference
        top = max(top, float(q[0, 2]))
    assert top <= CEILING - d_safe / 2 + 1e-6
    assert top > CEILING - d_safe / 2 - 0.05  # it did go up to the bound


def test_room_layout_round_trips_and_bad_values_are_one_line():
    s = load_formation("formation-camera", ROOM)
    assert s.room == "paper-room"
    assert formation_from_dict(s.to_dict(), "again") == s
    assert load_formation("formation-camera").room == "none"
    with pytest.raises(ScenarioError) as exc:
        load_formation("formation-camera", ["room.layout=attic"])
    msg = str(exc.value)
    assert "\n" not in msg and "room.layout" in msg and "paper-room" in msg


def test_a_start_through_the_ceiling_and_a_slot_too_near_it_are_refused():
    with pytest.raises(ScenarioError, match="vehicles.region") as exc:
        load_formation(
            "formation-camera", [*ROOM, "vehicles.region=[[0.5, 1.0, 1.4], [1.0, 7.0, 2.8]]"]
        )
    assert "ceiling" in str(exc.value)
    with pytest.raises(ScenarioError, match="room.layout") as exc:
        load_formation("formation-camera", [*ROOM, "formation.H0=2.6"])
    assert "slot" in str(exc.value) and "\n" not in str(exc.value)
