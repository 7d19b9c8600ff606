"""The engine floor above the laws: the plant, the safety layer, the stepper and the
simulation loop."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "Plant": "flocking.engine.plant",
    "PlantState": "flocking.engine.plant",
    "DoubleIntegrator": "flocking.engine.plant",
    "SafetyFilter": "flocking.engine.safety",
    "make_safety_filter": "flocking.engine.safety",
    "Stepper": "flocking.engine.stepper",
    "StepObserver": "flocking.engine.stepper",
    "SimConfig": "flocking.engine.simulation",
    "SimulationError": "flocking.engine.simulation",
    "simulate": "flocking.engine.simulation",
    "step": "flocking.engine.simulation",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
