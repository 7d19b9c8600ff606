"""Figures: they draw what they say, and stay cheap for huge flocks."""

from __future__ import annotations

import numpy as np

from flocking.model.obstacles import Obstacles
from flocking.model.trajectory import Trajectory
from flocking.runs.plots import draw_frame, panels_figure, save_figure, snapshot_figure


def _traj(n: int, frames: int = 3) -> Trajectory:
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.uniform(0, 1, size=(frames, n, 2)), axis=0) + rng.uniform(0, 50, (n, 2))
    p = np.ones((frames, n, 2))
    return Trajectory(
        t=np.arange(frames, dtype=float), q=q, p=p, path=np.zeros((frames, n)),
        labels=np.zeros((frames, n), dtype=np.int8), target_q=np.zeros((frames, 2)),
        target_p=np.zeros((frames, 2)), stop_reason="duration", dt=0.01,
        min_clearance_steps=np.full(n, np.inf), inside_steps=np.zeros(n, dtype=np.int64),
    )  # fmt: skip


def test_lattice_links_join_agents_at_distance_d():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    q = np.array([[0.0, 0.0], [7.0, 0.0], [30.0, 0.0]])
    stride = draw_frame(ax, q, np.zeros_like(q), Obstacles.none(), 7.0, 1.0)
    assert stride == 1
    links = ax.collections[0].get_segments()
    assert len(links) == 1
    np.testing.assert_allclose(sorted(map(tuple, links[0])), [(0.0, 0.0), (7.0, 0.0)])
    plt.close(fig)


def test_huge_flocks_are_drawn_as_a_subset(tmp_path):
    traj = _traj(45_000, frames=2)
    fig = snapshot_figure(traj, Obstacles.none(), 7.0, 1.0)
    assert "(1 agent in 3 drawn)" in fig.axes[0].get_title()
    save_figure(fig, tmp_path / "big.png")
    assert (tmp_path / "big.png").stat().st_size > 0


def test_panels_show_frames_over_time(tmp_path):
    traj = _traj(40, frames=7)
    fig = panels_figure(traj, Obstacles.from_lists(2, [([20.0, 20.0], 3.0)]), 7.0, 1.0, 6, "x")
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert titles[0] == "t = 0.0 s" and titles[-1] == "t = 6.0 s"
    save_figure(fig, tmp_path / "p.png")
