"""Quadrotor formation of the FMOA paper's Sec. 5.3: slot tables, assignment, CAPT trajectories.

:mod:`.slots` holds the paper's slot tables (corrected, as printed, layered) and their
placement; :mod:`.assignment` the paper's front-then-layers rule and optimal assignments;
:mod:`.capt` synchronised straight-line trajectories (Turpin, Michael & Kumar 2014).
"""

from . import compare as _compare  # noqa: F401  (registers the formation run kind)
from .assignment import RULES, Assignment, assign
from .capt import CaptPlan, plan_capt
from .errors import FormationError
from .slots import TABLES, FormationSpec, is_alpha_lattice, lattice_report, nearest_spacing

__all__ = [
    "RULES",
    "TABLES",
    "Assignment",
    "CaptPlan",
    "FormationError",
    "FormationSpec",
    "assign",
    "is_alpha_lattice",
    "lattice_report",
    "nearest_spacing",
    "plan_capt",
]
