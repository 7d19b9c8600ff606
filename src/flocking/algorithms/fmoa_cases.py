"""FMOA's case codes and numerical tolerances: one definition for the numpy decision, the numba
kernel and the figures."""

from __future__ import annotations

from enum import IntEnum


class Case(IntEnum):
    """Per-agent FMOA case at a step, as recorded in ``Trajectory.labels``."""

    NONE = 0  # not formed, no obstacle in the way
    A = 1  # eq. (6): head for the destination
    B = 2  # destination in front of the obstacle: unchanged
    C = 3  # eq. (7): nearer tangent, destination behind the obstacle
    D = 4  # eq. (8): tangent on p's side, p outside the cone
    FORMED = 5  # eq. (9) regime: flocking formed


CASE_NAMES: dict[int, str] = {
    Case.NONE: "none",
    Case.A: "(a) head for destination",
    Case.B: "(b) destination in front",
    Case.C: "(c) nearer tangent",
    Case.D: "(d) tangent, p outside cone",
    Case.FORMED: "formed (eq. 9)",
}

# plain ints for the numba kernel (compile-time constants there)
NONE, A, B, C, D, FORMED = (int(c) for c in Case)

CONE_TOL = 1e-12  # relative: v is in a cone when v . e > |v| cos(alpha) + CONE_TOL |v|
EDGE_TOL = 1e-12  # [rad] a direction this close to a cone's edge counts as outside
PERP_TOL = 1e-9  # relative: a candidate this close to parallel gives no turning side
ESCAPE_MARGIN = 1e-9  # [rad] how far past a cone's edge an escaping direction is put
TINY = 1e-300  # guards divisions by a norm that may be zero
