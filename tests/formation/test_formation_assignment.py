"""Assignment of six vehicles to six slots, checked against brute force over all 720 orders."""

from __future__ import annotations

from itertools import permutations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.formation import FormationError, FormationSpec
from flocking.formation.assignment import (
    assign,
    optimal_assignment,
    paper_assignment,
    paper_rule_loss,
)

PERMS = np.array(list(permutations(range(6))))  # (720, 6)
SLOTS = FormationSpec().slots()


def brute_force(starts, slots):
    """Per-order leg lengths (720, 6) by plain enumeration."""
    dist = np.linalg.norm(starts[:, None, :] - slots[None, :, :], axis=-1)
    return dist[np.arange(6), PERMS]


def random_cases(seed, cases, spread=5.0):
    rng = np.random.default_rng(seed)
    for _ in range(cases):
        starts = rng.uniform([-spread, -spread, 0.5], [spread, spread, 3.0], size=(6, 3))
        slots = rng.uniform([-spread, -spread, 0.5], [spread, spread, 3.0], size=(6, 3))
        yield starts, slots


@pytest.mark.parametrize("seed", range(4))
def test_optimal_objectives_match_brute_force(seed):
    for starts, slots in random_cases(seed, 50):
        legs = brute_force(starts, slots)
        total, sumsq, longest = legs.sum(1), (legs**2).sum(1), legs.max(1)
        r = optimal_assignment(starts, slots, "sum")
        assert r.value == pytest.approx(total.min(), rel=1e-12)
        assert r.total == pytest.approx(total.min(), rel=1e-12)
        r = optimal_assignment(starts, slots, "sumsq")
        assert r.value == pytest.approx(sumsq.min(), rel=1e-12)
        np.testing.assert_array_equal(r.permutation, PERMS[np.argmin(sumsq)])
        r = optimal_assignment(starts, slots, "bottleneck")
        assert r.value == pytest.approx(longest.min(), rel=1e-12)
        # Ties on the longest leg are broken by the sum of squares.
        tied = np.flatnonzero(longest <= longest.min() * (1 + 1e-12))
        assert r.sum_squares == pytest.approx(sumsq[tied].min(), rel=1e-12)


def test_bottleneck_tie_break_with_exact_ties():
    # One straggler 100 m away sets the longest leg for every order that sends it to slot 0;
    # the other five then tie on the bottleneck and the sum of squares decides.
    rng = np.random.default_rng(5)
    slots = np.vstack([[0.0, 10.0, 0.0], rng.uniform(-3, 3, size=(5, 3))])
    starts = np.vstack([[0.0, 110.0, 0.0], rng.uniform(-3, 3, size=(5, 3))])
    legs = brute_force(starts, slots)
    r = optimal_assignment(starts, slots, "bottleneck")
    assert r.permutation[0] == 0 and r.max == pytest.approx(100.0)
    tied = legs.max(1) == legs.max(1).min()
    assert tied.sum() == 120  # every order of the other five
    best = np.argmin(np.where(tied, (legs**2).sum(1), np.inf))
    np.testing.assert_array_equal(r.permutation, PERMS[best])
    np.testing.assert_array_equal(r.permutation, optimal_assignment(starts, slots).permutation)


@given(st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_paper_rule_is_never_better_than_the_sum_optimum(seed):
    rng = np.random.default_rng(seed)
    starts = rng.uniform([-6, -6, 0.5], [6, 6, 3.0], size=(6, 3))
    paper = paper_assignment(starts, SLOTS)
    best = optimal_assignment(starts, SLOTS, "sum")
    assert paper.total >= best.total * (1 - 1e-12)
    assert sorted(paper.permutation) == list(range(6))


def paper_rule_by_hand(starts, slots):
    """Per-vehicle reference of the rule: every front, brute force inside each layer."""
    best = None
    for front in range(6):
        others = sorted(
            (j for j in range(6) if j != front),
            key=lambda j: (np.linalg.norm(starts[j] - starts[front]), j),
        )
        layer2, layer3 = others[:2], others[2:]
        for p2 in permutations((1, 2)):
            for p3 in permutations((3, 4, 5)):
                perm = [0] * 6
                perm[front] = 0
                for v, s in zip(layer2, p2, strict=True):
                    perm[v] = s
                for v, s in zip(layer3, p3, strict=True):
                    perm[v] = s
                total = sum(np.linalg.norm(starts[i] - slots[perm[i]]) for i in range(6))
                if best is None or total < best[0] - 1e-12:
                    best = (total, perm)
    return best


def test_paper_rule_matches_a_per_vehicle_reference():
    for starts, _ in random_cases(7, 40):
        total, perm = paper_rule_by_hand(starts, SLOTS)
        r = paper_assignment(starts, SLOTS)
        assert r.total == pytest.approx(total, rel=1e-12)
        np.testing.assert_array_equal(r.permutation, perm)


def test_paper_rule_front_and_layers_are_by_nearness():
    # A cluster already in formation, shuffled: the rule recovers it exactly.
    rng = np.random.default_rng(3)
    order = rng.permutation(6)
    starts = SLOTS[order] + rng.normal(0, 0.05, (6, 3))
    r = paper_assignment(starts, SLOTS)
    np.testing.assert_array_equal(r.permutation, order)
    assert r.total < 0.5


def test_paper_rule_loss_is_measured_and_positive():
    loss = paper_rule_loss(np.random.default_rng(0), SLOTS, cases=300)
    assert loss.ratios.shape == (300,)
    assert loss.ratios.min() >= 1 - 1e-12
    assert 1.0 < loss.mean < loss.worst
    assert 0.0 < loss.optimal_fraction < 1.0
    print(
        f"paper rule / sum optimum over 300 cases: mean {loss.mean:.3f}, worst {loss.worst:.3f},"
        f" optimal in {loss.optimal_fraction:.0%}"
    )


def test_result_fields_are_consistent():
    starts, slots = next(random_cases(11, 1))
    for rule in ("paper", "sum", "sumsq", "bottleneck"):
        r = assign(starts, slots, rule)
        np.testing.assert_allclose(r.distances, np.linalg.norm(starts - r.goals(slots), axis=1))
        assert r.total == pytest.approx(r.distances.sum())
        assert r.max == pytest.approx(r.distances.max())
        assert r.sum_squares == pytest.approx((r.distances**2).sum())
        assert r.objective == rule


@pytest.mark.parametrize(
    ("call", "key"),
    [
        (lambda: assign(np.zeros((6, 3)), np.zeros((5, 3))), "slots"),
        (lambda: assign(np.zeros(3), np.zeros(3)), "starts"),
        (lambda: assign(np.full((6, 3), np.nan), np.zeros((6, 3))), "starts"),
        (lambda: assign(np.zeros((6, 3)), np.zeros((6, 3)), "greedy"), "rule"),
        (lambda: optimal_assignment(np.zeros((6, 3)), np.zeros((6, 3)), "paper"), "objective"),
        (lambda: paper_assignment(np.zeros((3, 3)), np.zeros((3, 3)), [0, 0, 1]), "layers"),
        (lambda: paper_assignment(np.zeros((3, 3)), np.zeros((3, 3)), [0, 2, 2]), "layers"),
    ],
)
def test_bad_inputs_are_refused_naming_the_key(call, key):
    with pytest.raises(FormationError, match=f"^{key}: "):
        call()
