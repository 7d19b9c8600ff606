"""Missions for ArduCopter SITL fleets: a built-in mission with the fleet's URLs and speedup."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from flocking.gcs.mission_file import GcsMission, mission_from_dict
from flocking.scenarios.toml_io import read_toml


def builtin_dict(name: str) -> dict:
    ref = resources.files("flocking.gcs") / "builtin" / f"{name}.toml"
    with resources.as_file(ref) as path:
        return read_toml(Path(path))


def fleet_mission(fleet, name: str = "six-arducopter", folder=None, **station) -> GcsMission:
    """Built-in mission ``name`` flown by ``fleet`` (its URLs in sysid order, its speedup as
    ``station.time_scale``), with ``station`` keys overridden."""
    d = builtin_dict(name)
    d["vehicle"] = [{"sysid": i.sysid, "url": i.url} for i in fleet.instances]
    d["station"] = {**d["station"], "time_scale": fleet.speedup, "status_every": 0.0, **station}
    return mission_from_dict(d, f"{name} on {len(fleet.instances)} ArduCopter SITL", folder)
