"""Simulated ArduCopter-compatible vehicles on MAVLink: ``flocking sitl`` and :class:`SimFleet`."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "SimFleet": "flocking.sitl.sim_vehicle",
    "SimVehicle": "flocking.sitl.sim_vehicle",
    "SimVideo": "flocking.sitl.video",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
