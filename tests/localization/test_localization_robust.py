"""Non-line-of-sight outliers: the robust losses beat plain least squares."""

import numpy as np

from flocking.localization import (
    MonteCarloConfig,
    RangingModel,
    paper_room_layout,
    run_monte_carlo,
)


def test_robust_loss_handles_nlos_outliers():
    lay = paper_room_layout(sigma=0.1)
    cfg = MonteCarloConfig(
        methods=("nls", "nls-soft_l1", "nls-huber"),
        n_trials=300,
        model=RangingModel(nlos_prob=0.1, nlos_mean=2.0),
    )
    res = run_monte_carlo(lay, cfg, np.random.default_rng(3))
    s = {m.method: m for m in res.summary()}
    assert s["nls"].n_failed == 0
    assert s["nls-soft_l1"].rmse < 0.5 * s["nls"].rmse
    assert s["nls-huber"].rmse < 0.5 * s["nls"].rmse
    assert s["nls-soft_l1"].median < 0.5 * s["nls"].median


def test_robust_loss_costs_little_without_outliers():
    lay = paper_room_layout(sigma=0.1)
    cfg = MonteCarloConfig(methods=("nls", "nls-soft_l1"), n_trials=300)
    s = {m.method: m for m in run_monte_carlo(lay, cfg, np.random.default_rng(4)).summary()}
    assert s["nls-soft_l1"].rmse < 1.15 * s["nls"].rmse
    assert s["nls"].ratio < 1.1
