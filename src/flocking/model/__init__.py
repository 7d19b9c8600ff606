"""The model floor under the laws: the world (state, target, obstacles), trajectories, the
settle rule and the metrics of a run."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "SwarmState": "flocking.model.world",
    "Target": "flocking.model.world",
    "World": "flocking.model.world",
    "GoalProvider": "flocking.model.world",
    "Obstacles": "flocking.model.obstacles",
    "BetaAgents": "flocking.model.obstacles",
    "beta_agents": "flocking.model.obstacles",
    "sphere_pairs": "flocking.model.obstacles",
    "Trajectory": "flocking.model.trajectory",
    "SettleRule": "flocking.model.settle",
    "formed_agents": "flocking.model.settle",
    "target_reached": "flocking.model.settle",
    "FrameMetrics": "flocking.model.metrics",
    "frame_metrics": "flocking.model.metrics",
    "summary": "flocking.model.metrics",
    "success_flags": "flocking.model.metrics",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
