"""Monte Carlo driver: summary statistics, failures, determinism, map."""

import numpy as np
import pytest

from flocking.localization import (
    LocalizationError,
    MonteCarloConfig,
    MonteCarloResult,
    RangingModel,
    box_layout,
    error_map,
    estimate,
    floor_2d_layout,
    paper_room_layout,
    run_monte_carlo,
    sample_positions,
)


def test_summary_statistics_from_known_errors():
    lay = box_layout()
    cfg = MonteCarloConfig(methods=("lls", "paper"), n_trials=5)
    e = np.array([0.1, 0.2, 0.3, 0.4, np.nan])
    res = MonteCarloResult(
        layout=lay,
        config=cfg,
        positions=np.zeros((5, 3)),
        crlb=np.array([0.1, 0.1, 0.2, 0.2, 0.5]),
        n_received=np.full(5, 8),
        errors={"lls": e, "paper": np.full(5, 0.2)},
        fallback={"lls": np.zeros(5, bool), "paper": np.array([1, 0, 1, 0, 0], bool)},
    )
    lls, paper = res.summary()
    assert (lls.method, lls.n_trials, lls.n_failed, lls.n_fallback) == ("lls", 5, 1, 0)
    assert lls.rmse == pytest.approx(np.sqrt(np.mean([0.01, 0.04, 0.09, 0.16])))
    assert lls.median == pytest.approx(0.25)
    assert lls.p95 == pytest.approx(np.percentile([0.1, 0.2, 0.3, 0.4], 95))
    assert lls.crlb_rmse == pytest.approx(np.sqrt(np.mean([0.01, 0.01, 0.04, 0.04])))
    assert lls.ratio == pytest.approx(lls.rmse / lls.crlb_rmse)
    assert paper.n_fallback == 2 and paper.n_failed == 0


def test_run_is_deterministic_and_counts_failures():
    lay = box_layout()
    cfg = MonteCarloConfig(
        methods=("paper", "lls", "nls"), n_trials=60, model=RangingModel(drop_prob=0.5)
    )
    r1 = run_monte_carlo(lay, cfg, np.random.default_rng(1))
    r2 = run_monte_carlo(lay, cfg, np.random.default_rng(1))
    for m in cfg.methods:
        np.testing.assert_array_equal(r1.errors[m], r2.errors[m])
    s = r1.summary()
    # With 8 nodes and half dropped, some trials keep fewer than 4 ranges.
    assert all(x.n_failed > 0 for x in s)
    assert all(x.n_failed < 60 for x in s)
    failed = np.isnan(r1.errors["lls"])
    np.testing.assert_array_equal(failed, np.isnan(r1.errors["nls"]))
    # Fewer than 4 ranges always fails; 4 or more can still fail if they are coplanar
    # (e.g. the 4 corners of one face), never silently.
    assert np.all(failed[r1.n_received < 4])
    assert np.all(np.isfinite(r1.errors["lls"][r1.n_received >= 6]))


def test_progress_callback_and_positions_inside_room():
    lay = paper_room_layout()
    calls = []
    cfg = MonteCarloConfig(methods=("lls",), n_trials=200, margin=0.5)
    res = run_monte_carlo(lay, cfg, np.random.default_rng(0), progress=lambda d, t: calls.append(d))
    assert calls[-1] == 200 and len(calls) >= 10
    assert np.all(res.positions >= np.array(lay.room_min) + 0.5)
    assert np.all(res.positions <= np.array(lay.room_max) - 0.5)
    with pytest.raises(LocalizationError, match="margin"):
        sample_positions(lay, 3, np.random.default_rng(0), margin=2.0)


def test_error_map_shapes_3d_and_2d():
    cfg = MonteCarloConfig(methods=("lls", "nls"))
    m = error_map(
        paper_room_layout(), cfg, np.random.default_rng(0), resolution=1.0, trials_per_cell=2
    )
    assert m.height == 1.5 and m.crlb.shape == (len(m.ys), len(m.xs))
    assert set(m.rmse) == {"lls", "nls"} and m.rmse["nls"].shape == m.crlb.shape
    assert np.all(np.isfinite(m.crlb)) and np.all(m.crlb > 0)
    m2 = error_map(
        floor_2d_layout(), cfg, np.random.default_rng(0), resolution=2.0, trials_per_cell=1
    )
    assert m2.height is None and m2.crlb.shape == (len(m2.ys), len(m2.xs))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"methods": ("nls", "magic")}, "unknown method 'magic'"),
        ({"methods": ()}, "no methods"),
        ({"methods": ("lls", "lls")}, "twice"),
        ({"n_trials": 0}, "n_trials"),
        ({"margin": -1.0}, "margin"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(LocalizationError, match=match):
        MonteCarloConfig(**kwargs)


def test_estimate_dispatch():
    a = box_layout().anchors
    r = np.linalg.norm(a - [1.0, 2.0, 1.0], axis=1)
    for m in ("paper", "lls", "nls", "nls-soft_l1", "nls-huber", "nls-cauchy"):
        est = estimate(m, a, r, 0.1)
        assert est.method == m
        np.testing.assert_allclose(est.position, [1.0, 2.0, 1.0], atol=1e-7)
    with pytest.raises(LocalizationError):
        estimate("nls-l7", a, r, 0.1)
