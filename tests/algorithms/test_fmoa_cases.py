"""The cases of FMOA (paper Sec. 3, Figure 4, eqs. 5-9) from constructed geometry.

Geometry used throughout (unless a test says otherwise): the agent at the origin, one obstacle of
radius R = 2 centred at (10, 0), r_safe = 2, so D = 4, rho = 10, d' = 6 <= r = 8.8 (detected) and
the cone half-angle alpha = asin(0.4) ~ 23.6 degrees. ``d_t1`` is d_q turned counter-clockwise by
alpha, ``d_t2`` clockwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from flocking.algorithms import FMOA, Case, FMOAParams
from flocking.algorithms.fmoa_decision import decide
from flocking.algorithms.fmoa_geometry import danger_pairs, in_cone
from flocking.core.geometry import det2, tangent_vectors
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

R_SAFE = 2.0
DETECT = 8.8
CENTER = np.array([10.0, 0.0])
RADIUS = 2.0
D = RADIUS + R_SAFE
ALPHA = math.asin(D / 10.0)


def rot(v, angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


D_T1 = rot(unit(CENTER), ALPHA)  # unit direction of the ccw tangent from the origin
D_T2 = rot(unit(CENTER), -ALPHA)


def one(p, q_gamma=None, formed=False, q=(0.0, 0.0), spheres=((CENTER, RADIUS),), dim=2):
    """decide() for a single agent."""
    q = np.asarray([q], dtype=float)
    obstacles = Obstacles.from_lists(dim, [(list(c), r) for c, r in spheres])
    pairs = danger_pairs(q, obstacles, R_SAFE, DETECT)
    g = None if q_gamma is None else np.asarray(q_gamma, dtype=float)
    return decide(
        q, np.asarray([p], dtype=float), np.array([formed]), pairs, g, detect_range=DETECT
    )


def assert_direction(red, expected, case):
    assert red.case[0] == case
    assert red.turned[0]
    np.testing.assert_allclose(red.direction[0], unit(expected), atol=1e-9)


# --- Figure 4 / eqs. (6)-(8): flocking not formed ----------------------------------------------


@pytest.mark.parametrize(
    ("p", "goal"),
    [
        ((1.0, 0.1), (0.0, 20.0)),  # ccw half, destination outside on the ccw side (eq. 6, first)
        ((1.0, -0.1), (3.0, -20.0)),  # cw half, destination outside on the cw side (second line)
        ((1.0, 0.1), (5.0, -15.0)),  # destination outside on the other side: treated the same
    ],
)
def test_case_a_heads_for_the_destination(p, goal):
    assert in_cone(np.array([p]), np.array([[1.0, 0.0]]), np.array([ALPHA]))[0]
    red = one(p, goal)
    # towards the destination: q_gamma - q (not the printed q - q_gamma)
    assert_direction(red, np.asarray(goal), Case.A)
    assert red.direction[0] @ np.asarray(goal) > 0


def test_case_a_uses_the_current_agent_position():
    q = np.array([3.0, -1.0])
    goal = np.array([3.0, 30.0])
    p = unit(CENTER - q) + np.array([0.0, 0.02])
    red = one(p, goal, q=q)
    assert_direction(red, goal - q, Case.A)


def test_case_b_destination_between_agent_and_obstacle_is_unchanged():
    red = one((1.0, 0.1), (3.0, 0.2))
    assert red.case[0] == Case.B
    assert not red.turned[0]
    # through the law as well: the velocity is returned as it was
    law = FMOA(FMOAParams(r_safe=R_SAFE, r=DETECT))
    q = np.zeros((1, 2))
    p = np.array([[1.0, 0.1]])
    world = World(
        Obstacles.from_lists(2, [(list(CENTER), RADIUS)]), Target(np.array([3.0, 0.2]), np.zeros(2))
    )
    out, case = law.redirect(SwarmState(0.0, q, p), world, Neighborhood.build(q, law.r), p.copy())
    np.testing.assert_array_equal(out, p)
    assert case[0] == Case.B


def test_destination_just_beyond_the_danger_circle_is_behind():
    """Along the ray the danger circle starts at 10 - 4 = 6: 5.9 is in front, 6.1 behind."""
    assert one((1.0, 0.0), (5.9, 0.0)).case[0] == Case.B
    assert one((1.0, 0.0), (6.1, 0.0)).case[0] == Case.C


@pytest.mark.parametrize(
    ("p", "expected"),
    [((1.0, 0.1), D_T1), ((1.0, 0.3), D_T1), ((1.0, -0.1), D_T2), ((1.0, -0.35), D_T2)],
)
def test_case_c_destination_behind_turns_to_the_nearer_tangent(p, expected):
    red = one(p, (30.0, 0.5))
    assert_direction(red, expected, Case.C)
    # the paper's vector v is the tangent vector d_t, of length sqrt(rho^2 - D^2)
    np.testing.assert_allclose(red.raw[0], expected * math.sqrt(100.0 - D * D), atol=1e-9)


@pytest.mark.parametrize(
    ("p", "expected"),
    [((0.3, 1.0), D_T1), ((1.0, 0.8), D_T1), ((0.3, -1.0), D_T2), ((1.0, -0.6), D_T2)],
)
def test_case_d_outside_the_cone_destination_behind_turns_to_the_tangent_on_p_side(p, expected):
    assert not in_cone(np.array([p]), np.array([[1.0, 0.0]]), np.array([ALPHA]))[0]
    # the paper's test of eq. (8): det[d_t1, p] > 0 on the ccw side, det[d_t2, p] < 0 on the cw
    if expected is D_T1:
        assert det2(D_T1, p) > 0
    else:
        assert det2(D_T2, p) < 0
    red = one(p, (30.0, -0.5))
    assert_direction(red, expected, Case.D)


def test_obstacle_not_pointed_into_is_ignored():
    # moving away / sideways, destination not behind the obstacle: case NONE, no turn
    for p in [(-1.0, 0.0), (0.0, 1.0), (0.5, -1.0)]:
        red = one(p, (0.0, 30.0))
        assert red.case[0] == Case.NONE
        assert not red.turned[0]
        red = one(p, None)
        assert red.case[0] == Case.NONE
        assert not red.turned[0]


def test_undetected_obstacle_is_ignored():
    # d' = 25 - 4 = 21 > r: nothing happens even heading straight at it with the target behind
    red = one((1.0, 0.0), (60.0, 0.0), spheres=((np.array([25.0, 0.0]), RADIUS),))
    assert red.case[0] == Case.NONE
    assert not red.turned[0]


def test_detection_range_is_d_prime_le_r():
    """d' = rho - D just below r detects, just above does not."""
    for rho, detected in [(4.0 + DETECT - 1e-6, True), (4.0 + DETECT + 1e-6, False)]:
        red = one((1.0, 0.0), None, spheres=((np.array([rho, 0.0]), RADIUS),))
        assert red.turned[0] == detected


def test_detection_includes_d_prime_equal_r():
    # rho = 12, D = 4, r = 8: d' = 8 = r exactly (all values exact in binary)
    q = np.zeros((1, 2))
    obstacles = Obstacles.from_lists(2, [([12.0, 0.0], 2.0)])
    pairs = danger_pairs(q, obstacles, 2.0, 8.0)
    assert len(pairs.agent) == 1


def test_target_free_world_turns_like_case_c():
    red = one((1.0, 0.1), None)
    assert_direction(red, D_T1, Case.C)


# --- eq. (9): flocking formed ------------------------------------------------------------------


def formed_pair_redirect(p, goal):
    """Agent 0 at the origin, agent 1 at distance d behind it, same velocity: both formed."""
    prm = FMOAParams(r_safe=R_SAFE, r=DETECT, d=7.0)
    law = FMOA(prm)
    q = np.array([[0.0, 0.0], [-7.0, 0.0]])
    p = np.array([p, p], dtype=float)
    world = World(
        Obstacles.from_lists(2, [(list(CENTER), RADIUS)]),
        Target(np.asarray(goal, dtype=float), np.zeros(2)),
    )
    nbrs = Neighborhood.build(q, law.r)
    return law.redirect(SwarmState(0.0, q, p), world, nbrs, p.copy()), p


def test_formed_heading_into_the_cone_turns_to_the_nearer_tangent_ignoring_the_destination():
    # the destination is outside the cone: not formed, this would be case A (head for it)
    (out, case), p = formed_pair_redirect((1.0, 0.1), (0.0, 20.0))
    assert case[0] == Case.FORMED
    np.testing.assert_allclose(out[0], D_T1 * np.linalg.norm(p[0]), atol=1e-9)
    # the other agent is 17 m from the centre (d' = 13 > r): unchanged
    np.testing.assert_array_equal(out[1], p[1])
    (out, case), p = formed_pair_redirect((1.0, -0.2), (0.0, 20.0))
    np.testing.assert_allclose(out[0], D_T2 * np.linalg.norm(p[0]), atol=1e-9)


def test_formed_not_heading_into_the_cone_is_unchanged():
    # not formed, this would be case D (destination behind the obstacle)
    (out, case), p = formed_pair_redirect((0.3, 1.0), (30.0, 0.0))
    assert case[0] == Case.FORMED
    np.testing.assert_array_equal(out, p)


def test_not_formed_when_the_neighbour_is_off_lattice_distance():
    law = FMOA(FMOAParams(r_safe=R_SAFE, r=DETECT, d=7.0, delta_d=0.5))
    q = np.array([[0.0, 0.0], [-5.0, 0.0]])  # | 5 - 7 | > delta_d
    p = np.array([[1.0, 0.1], [1.0, 0.1]])
    world = World(
        Obstacles.from_lists(2, [(list(CENTER), RADIUS)]),
        Target(np.array([0.0, 20.0]), np.zeros(2)),
    )
    out, case = law.redirect(SwarmState(0.0, q, p), world, Neighborhood.build(q, law.r), p.copy())
    assert case[0] == Case.A
    np.testing.assert_allclose(out[0], np.array([0.0, 1.0]) * np.linalg.norm(p[0]), atol=1e-9)


# --- head-on ------------------------------------------------------------------------------------


def test_head_on_without_destination_turns_counter_clockwise_deterministically():
    results = [one((1.0, 0.0), None) for _ in range(3)]
    for red in results:
        assert_direction(red, D_T1, Case.C)
        np.testing.assert_array_equal(red.direction, results[0].direction)


@pytest.mark.parametrize(("goal", "expected"), [((30.0, -3.0), D_T2), ((30.0, 3.0), D_T1)])
def test_head_on_turns_to_the_destination_side(goal, expected):
    red = one((2.0, 0.0), goal)
    assert_direction(red, expected, Case.C)


def test_head_on_formed_is_deterministic_and_counter_clockwise():
    (out1, _), p = formed_pair_redirect((1.0, 0.0), (30.0, 0.0))
    (out2, _), _ = formed_pair_redirect((1.0, 0.0), (30.0, 0.0))
    np.testing.assert_array_equal(out1, out2)
    np.testing.assert_allclose(out1[0], D_T1, atol=1e-9)


# --- magnitude ----------------------------------------------------------------------------------


def _sigma(s, eps):
    return (math.sqrt(1.0 + eps * s * s) - 1.0) / eps


def single_redirect(magnitude, p, goal, eps=0.1):
    law = FMOA(FMOAParams(r_safe=R_SAFE, r=DETECT, eps=eps, magnitude=magnitude))
    q = np.zeros((1, 2))
    p = np.array([p], dtype=float)
    world = World(
        Obstacles.from_lists(2, [(list(CENTER), RADIUS)]),
        None if goal is None else Target(np.asarray(goal, dtype=float), np.zeros(2)),
    )
    out, _ = law.redirect(SwarmState(0.0, q, p), world, Neighborhood.build(q, law.r), p.copy())
    return out[0]


@pytest.mark.parametrize("p", [(3.0, 0.4), (0.2, 0.01), (1.0, -0.3)])
def test_euclidean_magnitude_keeps_the_speed(p):
    out = single_redirect("euclidean", p, (40.0, 0.0))
    assert math.isclose(np.linalg.norm(out), np.linalg.norm(p), rel_tol=1e-12)
    assert abs(np.linalg.norm(out - np.asarray(p))) > 1e-3  # and it did turn


@pytest.mark.parametrize(("p", "eps"), [((3.0, 0.4), 0.1), ((0.5, -0.1), 0.3), ((8.0, 1.0), 0.05)])
def test_sigma_magnitude_is_the_literal_formula(p, eps):
    """||p||_sigma v / ||v||_sigma with v the tangent vector, of length sqrt(rho^2 - D^2)."""
    out = single_redirect("sigma", p, (40.0, 0.0), eps)
    side = D_T1 if p[1] > 0 else D_T2
    v = side * math.sqrt(10.0**2 - D**2)
    expected = _sigma(np.linalg.norm(p), eps) * v / _sigma(np.linalg.norm(v), eps)
    np.testing.assert_allclose(out, expected, rtol=1e-10)
    # the literal formula does not keep the speed
    assert not math.isclose(np.linalg.norm(out), np.linalg.norm(p), rel_tol=1e-3)


def test_sigma_magnitude_case_a_uses_the_destination_vector():
    goal = np.array([0.0, 25.0])
    p = np.array([2.0, 0.3])
    out = single_redirect("sigma", p, goal, 0.1)
    expected = _sigma(np.linalg.norm(p), 0.1) * goal / _sigma(np.linalg.norm(goal), 0.1)
    np.testing.assert_allclose(out, expected, rtol=1e-10, atol=1e-12)


# --- tangent vectors and the determinant tests ----------------------------------------------------

coord = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(qx=coord, qy=coord, cx=coord, cy=coord, frac=st.floats(0.01, 0.99))
def test_tangent_vectors_touch_the_danger_circle(qx, qy, cx, cy, frac):
    q = np.array([qx, qy])
    c = np.array([cx, cy])
    rho = float(np.linalg.norm(c - q))
    assume(rho > 1e-3)
    dan = frac * rho
    t1, t2 = tangent_vectors(q, c, dan)
    length = math.sqrt(rho**2 - dan**2)
    for t in (t1, t2):
        touch = q + t
        radius_vec = touch - c
        assert math.isclose(np.linalg.norm(t), length, rel_tol=1e-9, abs_tol=1e-9)
        assert math.isclose(np.linalg.norm(radius_vec), dan, rel_tol=1e-7, abs_tol=1e-7)
        # perpendicular to the radius at the tangent point
        assert abs(radius_vec @ t) <= 1e-7 * rho * rho
    # d_t1 counter-clockwise of d_q, d_t2 clockwise
    d_q = c - q
    assert det2(d_q, t1) > 0 > det2(d_q, t2)


@settings(max_examples=300, deadline=None)
@given(
    angle_q=st.floats(-math.pi, math.pi),
    angle_p=st.floats(-math.pi, math.pi),
    rho=st.floats(0.5, 100.0),
    frac=st.floats(0.02, 0.98),
    speed=st.floats(1e-3, 50.0),
)
def test_paper_determinant_test_agrees_with_in_cone(angle_q, angle_p, rho, frac, speed):
    d_q = rho * np.array([math.cos(angle_q), math.sin(angle_q)])
    p = speed * np.array([math.cos(angle_p), math.sin(angle_p)])
    t1, t2 = tangent_vectors(np.zeros(2), d_q, frac * rho)
    s1, s2 = det2(t1, p), det2(t2, p)
    scale = np.linalg.norm(t1) * speed
    assume(abs(s1) > 1e-9 * scale and abs(s2) > 1e-9 * scale)  # not on a tangent
    paper = bool(s1 < 0 and s2 > 0)
    ours = bool(in_cone(p[None], (d_q / rho)[None], np.array([math.asin(frac)]))[0])
    assert paper == ours


# --- several obstacles ---------------------------------------------------------------------------


def _points_into(direction, q, centers, dans):
    """Whether the ray from q along direction enters a cone of a danger circle (own check)."""
    for c, dd in zip(centers, dans, strict=True):
        d_q = c - q
        rho = np.linalg.norm(d_q)
        half = math.pi / 2 if rho <= dd else math.asin(dd / rho)
        cosang = (direction @ d_q) / (np.linalg.norm(direction) * rho)
        if cosang > math.cos(half) + 1e-9:
            return True
    return False


def _surrounded(q, centers, dans, samples=3600):
    """Every sampled direction lies in some cone."""
    ang = np.linspace(0.0, 2 * math.pi, samples, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    free = np.ones(samples, dtype=bool)
    for c, dd in zip(centers, dans, strict=True):
        d_q = c - q
        rho = np.linalg.norm(d_q)
        half = math.pi / 2 if rho <= dd else math.asin(dd / rho)
        free &= dirs @ (d_q / rho) <= math.cos(half) - 1e-6
    return not free.any()


obstacle = st.tuples(st.floats(-20.0, 20.0), st.floats(-20.0, 20.0), st.floats(0.5, 5.0))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    obs=st.lists(obstacle, min_size=1, max_size=4),
    p_angle=st.floats(-math.pi, math.pi),
    goal=st.one_of(st.none(), st.tuples(st.floats(-60.0, 60.0), st.floats(-60.0, 60.0))),
    formed=st.booleans(),
    r_safe=st.floats(0.0, 3.0),
)
def test_turned_velocity_never_points_into_a_detected_cone(obs, p_angle, goal, formed, r_safe):
    centers = np.array([[x, y] for x, y, _ in obs])
    radii = np.array([rr for _, _, rr in obs])
    q = np.zeros(2)
    # obstacles do not overlap each other and the agent is outside every obstacle
    for a in range(len(obs)):
        assume(np.linalg.norm(centers[a] - q) > radii[a] + 0.1)
        for b in range(a):
            assume(np.linalg.norm(centers[a] - centers[b]) > radii[a] + radii[b])
    obstacles = Obstacles.from_lists(
        2, [(list(c), rr) for c, rr in zip(centers, radii, strict=True)]
    )
    pairs = danger_pairs(q[None], obstacles, r_safe, DETECT)
    p = np.array([[math.cos(p_angle), math.sin(p_angle)]])
    g = None if goal is None else np.asarray(goal, dtype=float)
    red = decide(q[None], p, np.array([formed]), pairs, g, detect_range=DETECT)
    if not red.turned[0]:
        return
    det_c = obstacles.centers[pairs.sphere]
    det_d = obstacles.radii[pairs.sphere] + r_safe
    if _surrounded(q, det_c, det_d):
        return
    assert math.isclose(np.linalg.norm(red.direction[0]), 1.0, rel_tol=1e-9)
    assert not _points_into(red.direction[0], q, det_c, det_d)


def test_touching_obstacles_ahead_the_turn_clears_both():
    """Two circles touching at (10, 0) straight ahead: the turn must leave both danger regions."""
    spheres = ((np.array([10.0, -2.0]), 2.0), (np.array([10.0, 2.0]), 2.0))
    for p in [(1.0, 0.0), (1.0, 0.15), (1.0, -0.15)]:
        for goal in [None, (40.0, 0.0)]:
            red = one(p, goal, spheres=spheres)
            assert red.turned[0]
            direction = red.direction[0]
            centers = [c for c, _ in spheres]
            dans = [rr + R_SAFE for _, rr in spheres]
            assert not _points_into(direction, np.zeros(2), centers, dans)
            # and the straight ray misses both obstacles themselves (distance centre-ray > R)
            for c, rr in spheres:
                along = c @ direction
                miss = np.linalg.norm(c - along * direction) if along > 0 else np.linalg.norm(c)
                assert miss > rr + R_SAFE - 1e-6


def test_turn_out_of_one_cone_into_another_is_rotated_further():
    """The nearer tangent of the first obstacle heads straight into a second one."""
    first = (np.array([10.0, 0.0]), 2.0)
    # second obstacle sits on the ccw tangent ray of the first, detected (d' = 10 - 3 <= r)
    second_c = D_T1 * 10.0
    second = (second_c, 1.0)
    red = one((1.0, 0.05), None, spheres=(first, second))
    assert red.turned[0]
    assert red.case[0] == Case.C
    centers = [first[0], second[0]]
    dans = [first[1] + R_SAFE, second[1] + R_SAFE]
    assert _points_into(D_T1, np.zeros(2), [second[0]], [dans[1]])  # the naive turn would hit it
    assert not _points_into(red.direction[0], np.zeros(2), centers, dans)


# --- 3D -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("p", [(1.0, 0.1, 0.2), (1.0, -0.2, 0.05), (2.0, 0.0, -0.3)])
def test_3d_turn_in_the_plane_of_d_q_and_p(p):
    center = np.array([10.0, 0.0, 0.0])
    red = one(p, None, q=(0.0, 0.0, 0.0), spheres=((center, RADIUS),), dim=3)
    assert red.case[0] == Case.C
    assert red.turned[0]
    v = red.direction[0]
    p = np.asarray(p)
    # in the plane spanned by d_q and p
    assert abs(np.linalg.det(np.stack([center, p, v]))) < 1e-9
    # at angle alpha from d_q, on p's side
    assert math.isclose(math.acos(v @ unit(center)), ALPHA, rel_tol=1e-9)
    perp_p = p - (p @ unit(center)) * unit(center)
    assert v @ perp_p > 0


def test_3d_obstacle_behind_is_ignored():
    red = one(
        (-1.0, 0.3, 0.2), None, q=(0.0, 0.0, 0.0), spheres=((np.array([10.0, 0, 0]), 2.0),), dim=3
    )
    assert red.case[0] == Case.NONE
    assert not red.turned[0]
