"""Formation run folders: the resolved scenario, the flight (truth, estimates, attitude, rotor
speeds) as ``trajectory.npz``, ``metrics.json`` and the figure. Written atomically."""

from __future__ import annotations

from pathlib import Path

from flocking.formation.run import FormationResult
from flocking.runs.io import (
    METRICS,
    SCENARIO,
    TRAJECTORY,
    _atomic,
    begin_folder,
    save_trajectory,
    write_json,
    write_marker,
)
from flocking.scenarios.toml_io import dumps

FIGURE = "flight.png"


def save_formation_run(
    out: Path, result: FormationResult, figures: bool = True, marker: bool = True
) -> list[Path]:
    """Write ``result`` into ``out``; the written paths, figure last, then ``complete.json``
    (unless ``marker`` is False: a caller that writes more files marks the folder itself).

    ``trajectory.npz`` holds ``t`` (T,), true ``q``, ``p`` (T, n, 3) at the monitor rate (the
    last frame at the mission's duration), ``inside_steps`` (n,) (each vehicle's frames with its
    body inside an obstacle), ``min_clearance_steps`` (n,) [m] (its body's least clearance,
    ``inf`` without obstacles), and the channels ``goal_q`` (T, n, 3), ``att`` (T, n, 4),
    ``rotor`` (T, n, 4) [rad/s], ``ok`` (T, n) and, with localization on, ``q_est`` (T, n, 3).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    begin_folder(out)
    text = dumps(result.scenario.to_dict())
    _atomic(out / SCENARIO, lambda p: p.write_text(text))
    save_trajectory(result.trajectory, out / TRAJECTORY)
    write_json(result.metrics, out / METRICS)
    written = [out / SCENARIO, out / TRAJECTORY, out / METRICS]
    if figures:
        from flocking.formation.plots import flight_figure
        from flocking.runs.plots import save_figure

        tr = result.trajectory
        s = result.scenario
        fig = flight_figure(
            tr.t, tr.q, tr.channels.get("goal_q", result.log.goals), result.plan.obstacles,
            result.plan.tolerance,
            tr.channels.get("q_est"),
            title=f"{s.name}: {s.guidance.law}, {s.vehicles.count} x {s.vehicles.preset}, "
            f"seed {s.seed}" + (f", on_loss = {result.plan.on_loss}" if result.log.lost else ""),
            lost=result.log.lost_sphere_list(),
            perceived=None if result.perception is None else result.perception.last_estimates(),
            paths=list(result.log.paths),
        )  # fmt: skip
        save_figure(fig, out / FIGURE)
        written.append(out / FIGURE)
    if marker:
        # last: a folder without complete.json is partial (see flocking.runs.io)
        write_marker(out, [p.name for p in written], kind="formation")
    return written


def load_formation_run(folder: Path):
    """``(obstacles, trajectory, slot spacing [m], tolerance [m])`` of a formation run folder,
    for :func:`flocking.runs.plots.animate` (a top view of the flight)."""
    from flocking.formation.builtin_scenarios import load_formation
    from flocking.formation.slots import nearest_spacing
    from flocking.model.obstacles import Obstacles
    from flocking.runs.io import load_trajectory

    folder = Path(folder)
    scenario = load_formation(str(folder / SCENARIO))
    traj = load_trajectory(folder / TRAJECTORY)
    obstacles = Obstacles.from_lists(3, [(list(c), r) for c, r in scenario.spheres])
    spacing = nearest_spacing(scenario.formation.spec(scenario.vehicles.count).slots())
    return obstacles, traj, spacing, scenario.simulation.tolerance
