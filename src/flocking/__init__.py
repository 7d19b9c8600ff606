"""flocking: multi-agent flocking with obstacle avoidance (Olfati-Saber 2006 and FMOA).

The public API: what the README and the docs import, and what stays where it is when modules
move. Each name is imported on first use, so ``import flocking`` is quick::

    import flocking

    scenario = flocking.load_scenario("paper", algorithm="fmoa", seed=0)
    result = flocking.run_scenario(scenario)
    result.metrics["flocking_path_length"], result.trajectory.q.shape

The wings have their own public names: :mod:`flocking.quad`, :mod:`flocking.formation`,
:mod:`flocking.localization`, :mod:`flocking.experiments`, :mod:`flocking.gcs` (the ground
station) and :mod:`flocking.sitl` (simulated vehicles).
"""

from flocking.base.lazy import lazy_names
from flocking.base.plugins import provide
from flocking.base.version import __version__ as __version__

# the scenario build asks for global guidance by name, the commands for the kinds of run
# (flocking.base.plugins)
provide("guidance", "flocking.navigation.wiring")
provide("run-kind:formation", "flocking.formation.run_kind")

_WHERE = {
    # the engine
    "SwarmState": "flocking.model.world",
    "Target": "flocking.model.world",
    "World": "flocking.model.world",
    "Obstacles": "flocking.model.obstacles",
    "Trajectory": "flocking.model.trajectory",
    "SimConfig": "flocking.engine.simulation",
    "simulate": "flocking.engine.simulation",
    "Stepper": "flocking.engine.stepper",
    "DoubleIntegrator": "flocking.engine.plant",
    # the laws
    "ALGORITHMS": "flocking.algorithms",
    "FlockingLaw": "flocking.algorithms",
    "FMOA": "flocking.algorithms",
    "FMOAParams": "flocking.algorithms",
    "OlfatiSaber": "flocking.algorithms",
    "OlfatiSaberParams": "flocking.algorithms",
    "make_law": "flocking.algorithms",
    # scenarios and runs
    "Scenario": "flocking.scenarios",
    "load_scenario": "flocking.scenarios",
    "build_world": "flocking.scenarios",
    "RunResult": "flocking.runs.runner",
    "run_scenario": "flocking.runs.runner",
    # global guidance
    "Planner": "flocking.navigation",
    "PathGuide": "flocking.navigation",
    # formation flight, the station and its simulated vehicles
    "load_formation": "flocking.formation.builtin_scenarios",
    "run_formation": "flocking.formation.run",
    "load_mission": "flocking.gcs.mission_file",
    "fly_mission": "flocking.gcs.station",
    "SimFleet": "flocking.sitl.sim_vehicle",
    # errors
    "FlockingError": "flocking.base.errors",
}

__all__ = sorted([*_WHERE, "__version__"])
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
