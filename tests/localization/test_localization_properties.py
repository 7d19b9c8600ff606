"""Property tests: estimates move with the frame and ignore the node order."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.localization import (
    floor_2d_layout,
    lls_estimate,
    nls_estimate,
    paper_estimate,
    paper_room_layout,
)

ROOM = paper_room_layout()
FLOOR = floor_2d_layout()

METHODS = {
    "lls": (lambda a, r: lls_estimate(a, r), 1e-6),
    "paper": (lambda a, r: paper_estimate(a, r), 1e-6),
    # The iterative solver stops on a relative step tolerance: compare more loosely.
    "nls": (lambda a, r: nls_estimate(a, r, 0.1), 1e-4),
}


def _case(layout, seed):
    rng = np.random.default_rng(seed)
    lo = np.asarray(layout.room_min) + 0.5
    hi = np.asarray(layout.room_max) - 0.5
    x = rng.uniform(lo, hi)
    r = np.linalg.norm(layout.anchors - x, axis=1) + rng.normal(0, 0.1, len(layout.nodes))
    return layout.anchors, r


coord = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shift=st.tuples(coord, coord, coord),
    method=st.sampled_from(sorted(METHODS)),
    two_d=st.booleans(),
)
def test_translation_equivariant(seed, shift, method, two_d):
    layout = FLOOR if two_d else ROOM
    a, r = _case(layout, seed)
    t = np.asarray(shift[: layout.dim])
    f, tol = METHODS[method]
    np.testing.assert_allclose(f(a + t, r).position, f(a, r).position + t, atol=tol)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    perm=st.permutations(list(range(23))),
    method=st.sampled_from(sorted(METHODS)),
)
def test_node_order_invariant(seed, perm, method):
    a, r = _case(ROOM, seed)
    p = np.asarray(perm)
    f, tol = METHODS[method]
    e1, e2 = f(a, r), f(a[p], r[p])
    np.testing.assert_allclose(e2.position, e1.position, atol=tol)
    if method == "paper":
        assert e2.n_kept == e1.n_kept and e2.fallback == e1.fallback
