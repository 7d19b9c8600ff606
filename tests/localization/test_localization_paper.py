"""The paper's estimator: angle windows on reference geometries, vectorised vs a loop."""

from itertools import combinations
from math import comb

import numpy as np
import pytest

from flocking.localization import (
    SUPPLEMENT_CENTRE_DEG,
    evaluate_subsets,
    included_angle_cosines,
    paper_estimate,
    paper_room_layout,
    subset_indices,
)

# Regular tetrahedron centred on the origin, edge 2 sqrt(2).
TETRA = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])


def test_regular_tetrahedron_centre_angles_and_window():
    r = np.linalg.norm(TETRA, axis=1)
    c = included_angle_cosines(TETRA, r)
    off = c[~np.eye(4, dtype=bool)]
    # Law of cosines at the centre: a_ij = arccos(-1/3) = 109.47 deg, supplement 70.53 deg.
    np.testing.assert_allclose(off, -1.0 / 3.0, atol=1e-12)
    np.testing.assert_allclose(180.0 - np.degrees(np.arccos(off)), 70.528779, atol=1e-5)
    assert SUPPLEMENT_CENTRE_DEG[3] == pytest.approx(70.528779, abs=1e-6)
    # The supplement is compared with [70.53 - phi, 70.53 + phi]: passes even for tiny phi.
    ev = evaluate_subsets(TETRA, r, phi_deg=0.01, theta_deg=0.0, omega_deg=0.0)
    assert ev.pass_a.tolist() == [True]
    est = paper_estimate(TETRA, r, phi_deg=0.01)
    assert not est.fallback and est.n_kept == 1 and est.n_kept_b == 0
    np.testing.assert_allclose(est.position, 0.0, atol=1e-12)


def test_regular_tetrahedron_window_rejects_points_away_from_centre():
    # Far outside along a vertex direction all included angles are small (< 70.53 - 30).
    x = 20.0 * TETRA[0]
    r = np.linalg.norm(TETRA - x, axis=1)
    ev = evaluate_subsets(TETRA, r, phi_deg=30.0)
    assert not ev.pass_a[0]
    # Slightly off-centre: the six supplements spread around 70.53; a window of 2 deg
    # rejects, a window of 15 deg keeps.
    x = np.array([0.1, 0.05, -0.08])
    r = np.linalg.norm(TETRA - x, axis=1)
    supp = 180.0 - np.degrees(np.arccos(evaluate_subsets(TETRA, r).cos[0]))
    spread = np.abs(supp - SUPPLEMENT_CENTRE_DEG[3]).max()
    assert 2.0 < spread < 15.0
    assert not evaluate_subsets(TETRA, r, phi_deg=2.0).pass_a[0]
    assert evaluate_subsets(TETRA, r, phi_deg=15.0).pass_a[0]


def test_equilateral_triangle_centre_in_2d():
    tri = np.array([[np.cos(t), np.sin(t)] for t in np.radians([90.0, 210.0, 330.0])]) * 2.0
    r = np.linalg.norm(tri, axis=1)
    ev = evaluate_subsets(tri, r, phi_deg=0.01)
    np.testing.assert_allclose(np.degrees(np.arccos(ev.cos[0])), 120.0, atol=1e-9)
    assert ev.pass_a.tolist() == [True] and not ev.pass_b.any()
    assert SUPPLEMENT_CENTRE_DEG[2] == 60.0


def _apex_configuration(fourth_z):
    """Unknown node at the origin, apex of a regular tetrahedron on nodes 0-2 (60 deg apart)
    below it; node 3 on the z axis."""
    alpha = np.arccos(np.sqrt(2.0 / 3.0))  # cone half-angle: u_i . u_j = 1/2
    tri = [
        [np.sin(alpha) * np.cos(t), np.sin(alpha) * np.sin(t), -np.cos(alpha)]
        for t in np.radians([0.0, 120.0, 240.0])
    ]
    a = np.array([*(2.0 * np.array(tri)), [0.0, 0.0, fourth_z]])
    return a, np.linalg.norm(a, axis=1)


def test_second_test_keeps_apex_with_fourth_node_on_far_side():
    a, r = _apex_configuration(fourth_z=+2.0)
    c = included_angle_cosines(a, r)
    np.testing.assert_allclose(c[0, 1], 0.5, atol=1e-12)  # 60 deg
    ev = evaluate_subsets(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=1.0)
    assert not ev.pass_a[0] and ev.pass_b[0]
    est = paper_estimate(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=1.0)
    assert est.n_kept == 1 and est.n_kept_b == 1 and not est.fallback
    np.testing.assert_allclose(est.position, 0.0, atol=1e-12)


def test_second_test_rejects_fourth_node_on_near_side():
    # Perpendicular to the plane as well, but beyond the triangle: all rays in one cone.
    a, r = _apex_configuration(fourth_z=-3.0)
    ev = evaluate_subsets(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=1.0)
    assert not ev.pass_a[0] and not ev.pass_b[0]
    assert paper_estimate(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=1.0).fallback


def test_second_test_rejects_tilted_fourth_node():
    a, r = _apex_configuration(fourth_z=+2.0)
    a = a.copy()
    a[3] = [1.2, 0.0, 1.6]  # 37 deg off the normal
    r = np.linalg.norm(a, axis=1)
    assert not evaluate_subsets(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=10.0).pass_b[0]
    assert evaluate_subsets(a, r, phi_deg=30.0, theta_deg=1.0, omega_deg=40.0).pass_b[0]


# --- slow per-subset reference -------------------------------------------------------


def _reference(anchors, ranges, phi, theta, omega):
    """Loop over subsets with plain geometry (arccos, explicit planes, np.linalg.solve)."""
    n, dim = anchors.shape
    x_ref = np.linalg.lstsq(
        2 * (anchors[1:] - anchors[0]),
        (anchors[1:] ** 2).sum(1) - (anchors[0] ** 2).sum() - ranges[1:] ** 2 + ranges[0] ** 2,
        rcond=None,
    )[0]
    centre = 180.0 - SUPPLEMENT_CENTRE_DEG[dim]
    pass_a, pass_b, pos = [], [], []
    for s in combinations(range(n), dim + 1):
        ang = {}
        for i, j in combinations(range(dim + 1), 2):
            li, lj = ranges[s[i]], ranges[s[j]]
            lij = np.linalg.norm(anchors[s[i]] - anchors[s[j]])
            cos = (li**2 + lj**2 - lij**2) / (2 * li * lj)
            ang[i, j] = np.degrees(np.arccos(cos)) if abs(cos) <= 1 else np.nan
        a_ok = all(centre - phi <= v <= centre + phi for v in ang.values())
        b_ok = False
        if dim == 3 and not a_ok:
            for m in range(4):
                o = [k for k in range(4) if k != m]
                tri = all(60 - theta <= ang[i, j] <= 60 + theta for i, j in combinations(o, 2))
                p0, p1, p2 = anchors[[s[k] for k in o]]
                nrm = np.cross(p1 - p0, p2 - p0)
                v = anchors[s[m]] - x_ref
                with np.errstate(invalid="ignore"):
                    beta = np.degrees(
                        np.arcsin(abs(nrm @ v) / np.linalg.norm(nrm) / np.linalg.norm(v))
                    )
                far = np.sign(nrm @ v) != np.sign(nrm @ (p0 - x_ref))
                if tri and far and beta >= 90 - omega:
                    b_ok = True
        A = anchors[list(s)]
        M = 2 * (A[1:] - A[0])
        rhs = (A[1:] ** 2).sum(1) - (A[0] ** 2).sum() - ranges[list(s[1:])] ** 2 + ranges[s[0]] ** 2
        pos.append(
            np.linalg.solve(M, rhs) if abs(np.linalg.det(M)) > 1e-9 else np.full(dim, np.nan)
        )
        pass_a.append(a_ok)
        pass_b.append(b_ok)
    return np.array(pass_a), np.array(pass_b), np.array(pos), x_ref


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_matches_loop_reference_3d(seed):
    rng = np.random.default_rng(seed)
    lay = paper_room_layout()
    keep = np.sort(rng.choice(23, size=14, replace=False))
    a = lay.anchors[keep]
    x = rng.uniform([1, 1, 0.5], [9, 7, 2.5])
    r = np.linalg.norm(a - x, axis=1) + rng.normal(0, 0.05, len(a))
    phi, theta, omega = 50.0, 30.0, 40.0
    ref_a, ref_b, ref_pos, x_ref = _reference(a, r, phi, theta, omega)
    ev = evaluate_subsets(
        a, r, phi_deg=phi, theta_deg=theta, omega_deg=omega, solve_all=True, x_ref=x_ref
    )
    assert ev.subsets.shape == (comb(14, 4), 4)
    np.testing.assert_array_equal(ev.pass_a, ref_a)
    np.testing.assert_array_equal(ev.pass_b, ref_b)
    ok = ev.solvable
    np.testing.assert_allclose(ev.positions[ok], ref_pos[ok], rtol=1e-6, atol=1e-6)
    kept = ev.kept
    assert ref_a.sum() > 0 and ref_b.sum() > 0 and kept.sum() > 0
    est = paper_estimate(a, r, phi_deg=phi, theta_deg=theta, omega_deg=omega)
    np.testing.assert_allclose(est.position, ref_pos[(ref_a | ref_b) & ok].mean(0), atol=1e-9)


def test_loop_reference_exercises_second_test():
    # Over several random draws, some subsets pass only through test (b).
    lay = paper_room_layout()
    rng = np.random.default_rng(7)
    total_b = 0
    for _ in range(4):
        x = rng.uniform([1, 1, 0.5], [9, 7, 2.5])
        r = np.linalg.norm(lay.anchors - x, axis=1)
        ev = evaluate_subsets(lay.anchors, r, phi_deg=40.0, theta_deg=25.0, omega_deg=30.0)
        total_b += int(ev.pass_b.sum())
    assert total_b > 0


def test_vectorised_matches_loop_reference_2d():
    rng = np.random.default_rng(5)
    a = rng.uniform(0, 10, (9, 2))
    x = np.array([4.0, 5.0])
    r = np.linalg.norm(a - x, axis=1) + rng.normal(0, 0.05, 9)
    ref_a, ref_b, ref_pos, _ = _reference(a, r, 35.0, 0.0, 0.0)
    ev = evaluate_subsets(a, r, phi_deg=35.0, solve_all=True)
    np.testing.assert_array_equal(ev.pass_a, ref_a)
    assert not ev.pass_b.any() and ref_a.any()
    np.testing.assert_allclose(ev.positions[ev.solvable], ref_pos[ev.solvable], atol=1e-6)


def test_fallback_picks_smallest_noise_gain_subset():
    rng = np.random.default_rng(11)
    lay = paper_room_layout()
    a = lay.anchors[:12]
    x = np.array([4.0, 3.0, 1.2])
    r = np.linalg.norm(a - x, axis=1) + rng.normal(0, 0.05, 12)
    est = paper_estimate(a, r, phi_deg=0.0, theta_deg=0.0, omega_deg=0.0)
    assert est.fallback
    # Reference: |d x / d L|_F by finite differences of the subset solve.
    best, best_g = None, np.inf
    for s in combinations(range(12), 4):
        A = a[list(s)]
        M = 2 * (A[1:] - A[0])
        if abs(np.linalg.det(M)) / np.prod(np.linalg.norm(M, axis=1)) <= 1e-9:
            continue

        def solve(rr, A=A, M=M):
            return np.linalg.solve(
                M, (A[1:] ** 2).sum(1) - (A[0] ** 2).sum() - rr[1:] ** 2 + rr[0] ** 2
            )

        rs = r[list(s)]
        G = np.column_stack(
            [(solve(rs + 1e-6 * e) - solve(rs - 1e-6 * e)) / 2e-6 for e in np.eye(4)]
        )
        g = np.linalg.norm(G)
        if g < best_g:
            best, best_g = s, g
    assert tuple(est.subsets[0]) == best


def test_subset_indices():
    s = subset_indices(23, 4)
    assert s.shape == (8855, 4)
    assert len({tuple(row) for row in s}) == 8855
    assert np.all(np.diff(s, axis=1) > 0)
    est = paper_estimate(
        paper_room_layout().anchors,
        np.linalg.norm(paper_room_layout().anchors - [5, 4, 1.5], axis=1),
    )
    assert est.n_subsets == 8855


def test_negative_window_is_rejected():
    r = np.linalg.norm(TETRA, axis=1)
    with pytest.raises(ValueError, match="phi"):
        paper_estimate(TETRA, r, phi_deg=-1.0)
