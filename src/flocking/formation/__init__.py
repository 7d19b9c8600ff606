"""Quadrotor formation of the FMOA paper's Sec. 5.3: slot tables, assignment, CAPT trajectories.

:mod:`.slots` holds the paper's slot tables (corrected, as printed, layered) and their
placement; :mod:`.assignment` the paper's front-then-layers rule and optimal assignments;
:mod:`.capt` synchronised straight-line trajectories (Turpin, Michael & Kumar 2014).
"""

from flocking.base.lazy import lazy_names
from flocking.formation import run_kind as _run_kind  # noqa: F401  (registers formation runs)

_WHERE = {
    "RULES": "flocking.formation.assignment",
    "Assignment": "flocking.formation.assignment",
    "assign": "flocking.formation.assignment",
    "CaptPlan": "flocking.formation.capt",
    "plan_capt": "flocking.formation.capt",
    "FormationError": "flocking.formation.errors",
    "TABLES": "flocking.formation.slots",
    "FormationSpec": "flocking.formation.slots",
    "is_alpha_lattice": "flocking.formation.slots",
    "lattice_report": "flocking.formation.slots",
    "nearest_spacing": "flocking.formation.slots",
    "MissionPlan": "flocking.formation.plan",
    "fly_formation": "flocking.formation.mission",
    "FormationScenario": "flocking.formation.scenario",
    "load_formation": "flocking.formation.builtin_scenarios",
    "builtin_formations": "flocking.formation.builtin_scenarios",
    "FormationResult": "flocking.formation.run",
    "run_formation": "flocking.formation.run",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
