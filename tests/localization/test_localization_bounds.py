"""Cramer-Rao bound: closed forms and a Monte Carlo of the nonlinear estimator."""

import numpy as np
import pytest

from flocking.localization import (
    crlb_rmse,
    fisher_information,
    nls_estimate,
    paper_room_layout,
    simulate_ranges,
)
from flocking.localization.ranging import RangingModel


def test_square_centre_closed_form():
    # u_i at 45 deg: J = sum u u^T / s^2 = 2 I / s^2, tr J^-1 = s^2.
    a = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    np.testing.assert_allclose(fisher_information(a, [1.0, 1.0], 0.3), 2 * np.eye(2) / 0.09)
    assert crlb_rmse(a, [1.0, 1.0], 0.3) == pytest.approx(0.3, rel=1e-12)


def test_cube_centre_closed_form():
    # u_i = (+-1, +-1, +-1)/sqrt 3: J = (8/3) I / s^2, tr J^-1 = 9 s^2 / 8.
    a = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    assert crlb_rmse(a, [0.5, 0.5, 0.5], 0.2) == pytest.approx(0.2 * np.sqrt(9 / 8), rel=1e-12)


def test_per_node_sigma_and_mask():
    a = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    s = np.array([0.1, 0.2, 0.3, 0.4])
    x = np.array([0.7, 1.4])
    u = (x - a) / np.linalg.norm(x - a, axis=1)[:, None]
    J = sum(np.outer(ui, ui) / si**2 for ui, si in zip(u, s, strict=True))
    np.testing.assert_allclose(fisher_information(a, x, s), J)
    assert crlb_rmse(a, x, s) == pytest.approx(np.sqrt(np.trace(np.linalg.inv(J))))
    mask = np.array([True, False, True, True])
    J3 = sum(np.outer(u[i], u[i]) / s[i] ** 2 for i in (0, 2, 3))
    assert crlb_rmse(a, x, s, mask) == pytest.approx(np.sqrt(np.trace(np.linalg.inv(J3))))
    # Vectorised over positions.
    xs = np.array([x, [1.0, 1.0], [0.3, 0.2]])
    got = crlb_rmse(a, xs, s)
    assert got.shape == (3,)
    assert got[0] == pytest.approx(crlb_rmse(a, x, s))


def test_singular_information_gives_inf():
    # Position on the line of the nodes: all u_i parallel.
    a = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    assert crlb_rmse(a, [5.0, 0.0], 0.1) == np.inf


def test_bound_matches_nonlinear_least_squares_monte_carlo():
    lay = paper_room_layout(sigma=0.1)
    sig = lay.sigmas.copy()
    sig[::3] = 0.2  # unequal sigmas: the weighting must be right too
    x = np.array([3.7, 5.1, 1.4])
    n = 2000
    batch = simulate_ranges(
        np.tile(x, (n, 1)), lay.anchors, sig, RangingModel(), np.random.default_rng(42)
    )
    est = np.array([nls_estimate(lay.anchors, r, sig).position for r in batch.ranges])
    err = est - x
    rmse = np.sqrt(np.mean(np.sum(err**2, axis=1)))
    bound = crlb_rmse(lay.anchors, x, sig)
    # Relative standard error of the RMSE with 2000 trials is about 1 %.
    assert 0.95 < rmse / bound < 1.05
    # Per axis: the covariance of an efficient estimator is J^-1.
    cov = np.cov(err.T)
    Jinv = np.linalg.inv(fisher_information(lay.anchors, x, sig))
    np.testing.assert_allclose(np.diag(cov), np.diag(Jinv), rtol=0.12)
    # A bound from the wrong formula would be far off: 1 / sqrt(tr J), sigma instead of sigma^2.
    J = fisher_information(lay.anchors, x, sig)
    assert abs(1 / np.sqrt(np.trace(J)) / rmse - 1) > 0.3
    assert abs(crlb_rmse(lay.anchors, x, np.sqrt(sig)) / rmse - 1) > 0.3
