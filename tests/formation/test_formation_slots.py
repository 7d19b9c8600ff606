"""Slot tables of the paper's Sec. 5.3: geometry, placement, lattice check, validation."""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from flocking.formation import FormationError, FormationSpec
from flocking.formation.slots import (
    SLOT_LAYERS,
    is_alpha_lattice,
    lattice_report,
    layer_slots,
    nearest_spacing,
    paper_literal_slots,
    paper_slots,
    place,
    rotation,
    row_layers,
)

B30 = math.radians(30.0)


def pair_distances(p):
    return np.array([np.linalg.norm(p[i] - p[j]) for i, j in combinations(range(len(p)), 2)])


def test_paper_table_is_the_printed_one_with_rear_row_moved_back():
    L, b = 2.0, math.radians(35.0)
    t = math.tan(b)
    expected = [(0, L), (-L * t, 0), (L * t, 0), (-2 * L * t, -L), (0, -L), (2 * L * t, -L)]
    np.testing.assert_allclose(paper_slots(L, b)[:, :2], expected, atol=1e-12)
    literal = [(0, L), (-L * t, 0), (L * t, 0), (-2 * L * t, 0), (0, -L), (2 * L * t, 0)]
    np.testing.assert_allclose(paper_literal_slots(L, b)[:, :2], literal, atol=1e-12)
    # The printed table puts four slots on the line y = 0.
    assert np.sum(np.isclose(paper_literal_slots(L, b)[:, 1], 0.0)) == 4


@pytest.mark.parametrize("L", [0.5, 2.0, 3.7])
def test_paper_table_at_30_deg_is_a_triangular_lattice_at_2_L_tan_beta(L):
    s = paper_slots(L, B30)
    d = 2 * L * math.tan(B30)
    assert d == pytest.approx(L / math.cos(B30))
    dist = np.sort(pair_distances(s))
    # A triangle of 1 + 2 + 3 points: 9 unit edges, then 3 at sqrt(3) d, 3 at 2 d.
    np.testing.assert_allclose(dist[:9], d, rtol=1e-12)
    np.testing.assert_allclose(dist[9:12], math.sqrt(3) * d, rtol=1e-12)
    np.testing.assert_allclose(dist[12:], 2 * d, rtol=1e-12)
    assert nearest_spacing(s) == pytest.approx(d)
    rep = lattice_report(s)
    assert rep.is_lattice and rep.neighbour_pairs == 9 and rep.spacing == pytest.approx(d)
    print(f"paper table, L = {L} m, beta = 30 deg: nearest spacing {rep.spacing:.4f} m")


def test_literal_table_is_not_a_lattice_and_its_nearest_spacing_is_L_tan_beta():
    s = paper_literal_slots(2.0, B30)
    assert nearest_spacing(s) == pytest.approx(2.0 * math.tan(B30))
    assert not is_alpha_lattice(s)
    # Not at the corrected table's spacing either: pairs at L tan b are then neighbours.
    assert not is_alpha_lattice(s, d=4.0 * math.tan(B30))


@pytest.mark.parametrize("deg", [20.0, 25.0, 29.0, 31.0, 35.0])
def test_paper_table_off_30_deg_is_not_a_lattice_for_kappa_1_2(deg):
    assert not is_alpha_lattice(paper_slots(2.0, math.radians(deg)), kappa=1.2)


def test_wide_wedge_is_a_lattice_only_because_the_row_pairs_leave_the_range():
    # beta = 40 deg: row neighbours 2 L t are 1.29 x the diagonal, beyond r = 1.2 d.
    s = paper_slots(2.0, math.radians(40.0))
    assert is_alpha_lattice(s, kappa=1.2)
    assert not is_alpha_lattice(s, kappa=1.3)


def test_lattice_check_can_fail_on_deviation_and_on_connectivity():
    s = paper_slots(2.0, B30)
    assert not is_alpha_lattice(s, d=2.0)  # neighbours are 2.309 apart, not 2
    moved = s.copy()
    moved[0, 1] += 0.01
    rep = lattice_report(moved, d=lattice_report(s).d)
    assert not rep.is_lattice and rep.max_deviation > 0.005
    far = np.vstack([s, s[:1] + [50.0, 0, 0]])
    assert not lattice_report(far, d=lattice_report(s).d).connected


def test_layers_table_follows_the_papers_steps_and_reduces_to_paper():
    h0, h, l1, l2 = 3.0, 0.6, 1.5, 2.5
    s = layer_slots(h0, h, l1, l2)
    np.testing.assert_allclose(s[:, 2], [h0, h0 - h, h0 - h, h0 - 2 * h, h0 - 2 * h, h0 - 2 * h])
    np.testing.assert_array_equal(row_layers(6), SLOT_LAYERS)
    # Layers are l1 apart along the heading; neighbours within a layer l2 apart.
    np.testing.assert_allclose(s[:, 1], [l1, 0, 0, -l1, -l1, -l1])
    np.testing.assert_allclose(np.diff(s[1:3, 0]), l2)
    np.testing.assert_allclose(np.diff(s[3:, 0]), l2)
    # The front vehicle is above the middle of layer 2, the middle of layer 3 behind it.
    assert s[0, 0] == pytest.approx(s[1:3, 0].mean()) == pytest.approx(s[4, 0])
    L = 1.7
    flat = layer_slots(0.0, 0.0, L, 2 * L * math.tan(B30))
    np.testing.assert_allclose(flat, paper_slots(L, B30), atol=1e-12)


@given(
    heading=st.floats(-10, 10),
    centre=st.tuples(*[st.floats(-100, 100)] * 3),
    b=st.floats(0.1, 1.4),
)
def test_placement_is_a_rigid_motion_with_front_along_heading(heading, centre, b):
    s = paper_slots(2.0, b, h0=1.0)
    w = place(s, centre, heading)
    np.testing.assert_allclose(pair_distances(w), pair_distances(s), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(w[:, 2], centre[2] + 1.0, atol=1e-9)
    # The front slot is ahead of the layer-2 midpoint (the origin) along the heading.
    ahead = (w[0] - np.asarray(centre)) @ [math.cos(heading), math.sin(heading), 0.0]
    assert ahead == pytest.approx(2.0)
    # Layer 2's first slot is on the left: right = (sin psi, -cos psi).
    right = (w[1] - np.asarray(centre)) @ [math.sin(heading), -math.cos(heading), 0.0]
    assert right < 0
    r = rotation(heading)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_heading_north_is_the_formation_frame():
    s = paper_slots(2.0, B30)
    np.testing.assert_allclose(place(s, [1.0, 2.0, 3.0], math.pi / 2), s + [1, 2, 3], atol=1e-12)
    east = place(s, [0, 0, 0], 0.0)
    np.testing.assert_allclose(east[0], [2.0, 0.0, 0.0], atol=1e-12)


def test_spec_builds_the_selected_table():
    spec = FormationSpec()
    assert spec.table == "paper" and spec.count == 6
    np.testing.assert_allclose(spec.slots(), paper_slots(2.0, B30, h0=2.0), atol=1e-12)
    spec = FormationSpec(table="paper-literal", centre=(5, 5, 0), heading=0.0)
    np.testing.assert_allclose(
        spec.slots(), place(paper_literal_slots(2.0, B30, 2.0), (5, 5, 0), 0.0), atol=1e-12
    )
    spec = FormationSpec(table="layers", H0=2.5, H=0.75)
    assert spec.slots()[:, 2].tolist() == pytest.approx([2.5, 1.75, 1.75, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(spec.layers(), SLOT_LAYERS)


@pytest.mark.parametrize("count", [1, 3, 10, 15])
def test_row_tables_generalise_to_triangular_counts(count):
    spec = FormationSpec(count=count)
    s = spec.slots()
    assert s.shape == (count, 3)
    if count > 1:
        assert is_alpha_lattice(s)
        assert nearest_spacing(s) == pytest.approx(4 * math.tan(B30))
    assert FormationSpec(table="layers", count=count, H=0.1).slots().shape == (count, 3)


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"table": "wedge"}, "table"),
        ({"L": 0.0}, "L"),
        ({"L": float("nan")}, "L"),
        ({"L": True}, "L"),
        ({"beta": math.pi / 2}, "beta"),
        ({"beta": -0.1}, "beta"),
        ({"H": -1.0}, "H"),
        ({"L1": 0}, "L1"),
        ({"L2": float("inf")}, "L2"),
        ({"H0": -1.0}, "H0"),
        ({"centre": (0.0, 1.0)}, "centre"),
        ({"centre": (0.0, 1.0, float("nan"))}, "centre"),
        ({"heading": float("inf")}, "heading"),
        ({"count": 0}, "count"),
        ({"count": 6.0}, "count"),
        ({"table": "paper-literal", "count": 10}, "count"),
        ({"table": "layers", "H0": 1.0, "H": 0.6}, "H"),
    ],
)
def test_spec_validation_names_the_key(kwargs, key):
    with pytest.raises(FormationError) as err:
        FormationSpec(**kwargs)
    msg = str(err.value)
    assert msg.startswith(f"{key}: ") and "\n" not in msg
    assert isinstance(err.value, ValueError)
