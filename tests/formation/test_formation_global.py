"""Global guidance of a formation (issue 24): each vehicle's own 3D path to its slot round a
wall that stops the reactive law, on the formation simulator; its plan in the metrics and the
figure; bad input refused before anything flies."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.formation.builtin_scenarios import load_formation
from flocking.formation.run import run_formation
from flocking.navigation.field import point_clearance
from flocking.scenarios import ScenarioError

WALL = "formation-wall"
SHORT = ["simulation.duration=25"]  # guided: formed in about 12 s (seed 0)


@pytest.fixture(scope="module")
def flights():
    """The built-in wall scenario, seed 0, without and with global guidance."""
    off = run_formation(load_formation(WALL, SHORT))
    on = run_formation(load_formation(WALL, SHORT + ['guidance.global="per-agent"']))
    return off, on


@pytest.mark.slow
def test_six_behind_a_wall_reach_their_slots_with_guidance_and_not_without(flights):
    off, on = flights
    tol = on.plan.tolerance
    assert off.metrics["formation_rms_final"] > 10 * tol  # stopped in front of the wall
    assert off.metrics["time_to_formation"] is None
    assert on.metrics["formation_rms_final"] < tol
    assert on.metrics["time_to_formation"] is not None
    for r in (off, on):
        assert r.metrics["collision_steps"] == 0 and r.metrics["inside_steps"] == 0
    # the guided vehicles all went round the wall (its plane at x = 3.6 m); without guidance
    # vehicles are left in the pocket in front of it
    assert (on.trajectory.q[-1, :, 0] > 4.5).all()
    assert (off.trajectory.q[-1, :, 0] < 3.6).sum() >= 2


@pytest.mark.slow
def test_the_plan_is_in_the_metrics_and_each_path_ends_at_its_slot(flights):
    off, on = flights
    assert off.metrics["planning_s"] == 0 and off.metrics["replans"] == 0
    assert on.metrics["global_guidance"] == "per-agent"
    assert on.metrics["planning_s"] > 0 and on.metrics["replans"] == 0
    paths = on.log.paths
    assert len(paths) == 6 and off.log.paths == ()
    goals = on.log.goals
    h = on.plan.nav_resolution
    for path, goal in zip(paths, goals, strict=True):
        assert np.linalg.norm(path[-1] - goal) <= h * np.sqrt(3)  # ends in its slot's cell
        # keeps the clearance of the grown spheres (the cell centres of a free path)
        assert point_clearance(path, on.plan.obstacles).min() > on.plan.law_params["d_prime"]


@pytest.mark.slow
def test_the_figure_draws_the_planned_paths(flights, tmp_path):
    from flocking.formation.io import save_formation_run

    _, on = flights
    written = save_formation_run(tmp_path / "run", on)
    assert any(p.suffix == ".png" for p in written)


@pytest.mark.parametrize(
    "items, words",
    [
        (['guidance.global="carrot"'], ["guidance.global", "off, per-agent"]),
        (['guidance.global="per-agent"', "guidance.resolution=0"], ["guidance.resolution"]),
        (['guidance.global="per-agent"', "guidance.resolution=0.0005"],
         ["guidance.resolution", "GB"]),
        (['guidance.global="per-agent"', "guidance.law=capt"], ["guidance.global", "capt"]),
        (['guidance.global="per-agent"', "perception.camera=on"],
         ["guidance.global", "perception.camera"]),
    ],
)  # fmt: skip
def test_bad_global_guidance_is_refused_in_one_line(items, words):
    with pytest.raises(ScenarioError) as exc:
        load_formation(WALL, items)
    msg = str(exc.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_slot_in_no_free_cell_is_refused():
    # a sphere 0.6 m from slot 0 (the law holds a vehicle 0.58 m off), on the side where the
    # slot's cell centre on a 1 m grid lies: that cell is within the guidance's clearance
    from flocking.formation.nav import room_grid
    from flocking.formation.scenario_plan import mission_plan
    from flocking.model.obstacles import Obstacles

    base = load_formation(WALL)
    slot = mission_plan(base).slots[0]
    region = np.asarray(base.vehicles.region)
    for axis in range(3):
        for sign in (1.0, -1.0):
            centre = slot.copy()
            centre[axis] += sign * 0.9
            spheres = [(list(c), r) for c, r in base.spheres] + [(list(centre), 0.3)]
            obstacles = Obstacles.from_lists(3, spheres)
            grid = room_grid(np.vstack([region, [slot]]), obstacles, 1.0, base.guidance.margin)
            cell = grid.centre_of(grid.cell_of(slot[None]))[0]
            if np.linalg.norm(cell - centre) - 0.3 <= 0.58:
                break
        else:
            continue
        break
    table = ", ".join(f"{{center = {list(map(float, c))}, radius = {r}}}" for c, r in spheres)
    items = ['guidance.global="per-agent"', "guidance.resolution=1.0",
             f"obstacles.spheres=[{table}]"]  # fmt: skip
    with pytest.raises(ScenarioError, match="guidance.global: slot 0 .* in no free cell"):
        load_formation(WALL, items)
    load_formation(WALL, items[2:])  # the same sphere without global guidance is fine


def test_the_key_round_trips_and_defaults_off():
    s = load_formation(WALL)
    assert s.guidance.global_ == "off" and s.to_dict()["guidance"]["global"] == "off"
    on = load_formation(WALL, ['guidance.global="per-agent"'])
    from flocking.formation.scenario import formation_from_dict

    assert formation_from_dict(on.to_dict(), "again") == on
