"""Global guidance around concave obstacles: a navigation function over the free space
(:mod:`~flocking.navigation.field`) and the navigation targets it gives a flock
(:mod:`~flocking.navigation.guide`), wired into flocking scenarios' ``[guidance]`` table by
:mod:`~flocking.navigation.wiring`."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "Grid": ".field",
    "NavigationField": ".field",
    "PlanError": ".field",
    "Planner": ".field",
    "plan": ".field",
    "GuidanceSettings": ".guide",
    "OwnPathGuide": ".own_paths",
    "Sight": ".sight",
    "PathGuide": ".guide",
    "PlanStats": ".guide",
    "guide_for": ".wiring",
    "scenario_grid": ".wiring",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
