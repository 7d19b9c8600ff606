"""Exact recovery without noise, dropped ranges, and bad input for every estimator."""

import numpy as np
import pytest

from flocking.localization import (
    LocalizationError,
    box_layout,
    floor_2d_layout,
    lls_estimate,
    nls_estimate,
    paper_estimate,
    paper_room_layout,
)

ESTIMATORS = {
    "lls": lambda a, r: lls_estimate(a, r),
    "nls": lambda a, r: nls_estimate(a, r, 0.1),
    "nls-soft_l1": lambda a, r: nls_estimate(a, r, 0.1, loss="soft_l1"),
    "nls-huber": lambda a, r: nls_estimate(a, r, 0.1, loss="huber"),
    "paper": lambda a, r: paper_estimate(a, r),
}

LAYOUTS = {"paper-room": paper_room_layout(), "box": box_layout(), "floor-2d": floor_2d_layout()}


def _points(layout, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.asarray(layout.room_min) + 0.3
    hi = np.asarray(layout.room_max) - 0.3
    return rng.uniform(lo, hi, (n, layout.dim))


@pytest.mark.parametrize("method", ESTIMATORS)
@pytest.mark.parametrize("layout_name", LAYOUTS)
def test_exact_recovery_without_noise(method, layout_name):
    layout = LAYOUTS[layout_name]
    a = layout.anchors
    for x in _points(layout, 5, seed=len(layout_name)):
        r = np.linalg.norm(a - x, axis=1)
        est = ESTIMATORS[method](a, r)
        assert est.position.shape == (layout.dim,)
        np.testing.assert_allclose(est.position, x, atol=1e-7)
        assert est.used.tolist() == list(range(len(a)))


def test_paper_fallback_is_exact_and_flagged_without_noise():
    a = paper_room_layout().anchors
    x = np.array([3.3, 2.2, 1.1])
    r = np.linalg.norm(a - x, axis=1)
    est = paper_estimate(a, r, phi_deg=0.0, theta_deg=0.0, omega_deg=0.0)
    assert est.fallback and est.n_kept == 0
    assert est.subsets.shape == (1, 4)
    assert "no subset passed" in est.message
    np.testing.assert_allclose(est.position, x, atol=1e-7)
    normal = paper_estimate(a, r, phi_deg=60.0)
    assert not normal.fallback and normal.n_kept > 0


@pytest.mark.parametrize("method", ESTIMATORS)
def test_dropped_ranges_are_left_out(method):
    a = paper_room_layout().anchors
    x = np.array([6.0, 3.0, 2.0])
    r = np.linalg.norm(a - x, axis=1)
    r[[0, 5, 11]] = np.nan
    est = ESTIMATORS[method](a, r)
    np.testing.assert_allclose(est.position, x, atol=1e-7)
    assert 0 not in est.used and 5 not in est.used and len(est.used) == 20


@pytest.mark.parametrize("method", ESTIMATORS)
def test_too_few_ranges_is_an_error(method):
    a = box_layout().anchors
    r = np.linalg.norm(a - [1.0, 2.0, 1.0], axis=1)
    with pytest.raises(LocalizationError, match="at least 4 ranges"):
        ESTIMATORS[method](a[:3], r[:3])
    r[:5] = np.nan  # 3 left
    with pytest.raises(LocalizationError, match="5 dropped"):
        ESTIMATORS[method](a, r)


def test_nan_policy_raise():
    a = box_layout().anchors
    r = np.linalg.norm(a - [1.0, 2.0, 1.0], axis=1)
    r[2] = np.nan
    with pytest.raises(LocalizationError, match="NaN"):
        lls_estimate(a, r, nan_policy="raise")
    with pytest.raises(LocalizationError, match="NaN"):
        paper_estimate(a, r, nan_policy="raise")
    with pytest.raises(LocalizationError, match="NaN"):
        nls_estimate(a, r, nan_policy="raise")


@pytest.mark.parametrize("method", ESTIMATORS)
def test_coplanar_nodes_in_3d_are_an_error(method):
    lay = paper_room_layout()
    ceiling = lay.anchors[:9]  # all at z = 3: the mirror image below/above is as good
    r = np.linalg.norm(ceiling - [4.0, 4.0, 1.0], axis=1)
    with pytest.raises(LocalizationError, match="coplanar"):
        ESTIMATORS[method](ceiling, r)


@pytest.mark.parametrize("method", ESTIMATORS)
def test_collinear_nodes_in_2d_are_an_error(method):
    a = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [5.0, 0.0]])
    r = np.linalg.norm(a - [1.0, 1.0], axis=1)
    with pytest.raises(LocalizationError, match="collinear"):
        ESTIMATORS[method](a, r)


@pytest.mark.parametrize("method", ESTIMATORS)
def test_duplicate_nodes_are_an_error(method):
    a = box_layout().anchors
    a = np.vstack([a, a[3]])
    r = np.linalg.norm(a - [1.0, 2.0, 1.0], axis=1)
    with pytest.raises(LocalizationError, match="3 and 8 coincide"):
        ESTIMATORS[method](a, r)


@pytest.mark.parametrize(
    ("anchors", "ranges", "match"),
    [
        (np.zeros((5, 4)), np.ones(5), "array"),
        (box_layout().anchors, np.ones(7), "expected 8 ranges"),
        (box_layout().anchors, np.r_[np.ones(7), np.inf], "infinite"),
        (np.r_[box_layout().anchors[:7], [[np.nan, 0, 0]]], np.ones(8), "finite"),
    ],
)
def test_malformed_input(anchors, ranges, match):
    with pytest.raises(LocalizationError, match=match):
        lls_estimate(anchors, ranges)


def test_localization_error_is_value_error_and_one_line():
    with pytest.raises(ValueError) as info:
        paper_estimate(box_layout().anchors[:2], [1.0, 2.0])
    assert "\n" not in str(info.value)


def test_nls_rejects_unknown_loss_and_reports_status():
    a = box_layout().anchors
    r = np.linalg.norm(a - [1.0, 2.0, 1.0], axis=1)
    with pytest.raises(LocalizationError, match="unknown loss"):
        nls_estimate(a, r, loss="l7")
    est = nls_estimate(a, r, 0.1, x0=[9.0, 7.0, 2.0])
    assert est.success and est.method == "nls"
    np.testing.assert_allclose(est.position, [1.0, 2.0, 1.0], atol=1e-7)
    assert nls_estimate(a, r, loss="huber").method == "nls-huber"


def test_estimate_is_read_only():
    a = box_layout().anchors
    est = lls_estimate(a, np.linalg.norm(a - 1.0, axis=1))
    with pytest.raises(ValueError):
        est.position[0] = 0.0
