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
    ``station.time_scale``, on the vehicles' clock: ``station.clock = "vehicles"``), with
    ``station`` keys overridden."""
    d = builtin_dict(name)
    d["vehicle"] = [{"sysid": i.sysid, "url": i.url} for i in fleet.instances]
    d["station"] = {
        **d["station"],
        "time_scale": fleet.speedup,
        "clock": "vehicles",  # SITL runs at most --speedup: mission time keeps its pace
        "status_every": 0.0,
        **station,
    }
    return mission_from_dict(d, f"{name} on {len(fleet.instances)} ArduCopter SITL", folder)


class InTransit:
    """The station's observer (``fly_mission(..., observer=...)``) that acts once, ``after`` s
    of mission time into the transit, counted from the mission's first command after the
    takeoff: :meth:`act` is called then with the fleet and the mission time. On the mission's
    own clock and its phase, not on the wall clock: on a loaded machine the takeoff takes
    longer, the act still lands in the transit."""

    def __init__(self, after: float):
        self.after = after
        self.t_first: float | None = None
        self.acted = False

    def act(self, fleet, t: float) -> None:
        """What to do in the transit (a subclass's)."""
        raise NotImplementedError

    def flying(self, fleet, plan, mission):
        observer = self

        class Watched:
            def __getattr__(self, name):
                return getattr(fleet, name)

            def command(self, setpoint) -> None:
                fleet.command(setpoint)
                t = fleet.clock()
                if observer.t_first is None:
                    observer.t_first = t
                elif not observer.acted and t - observer.t_first >= observer.after:
                    observer.acted = True
                    observer.act(fleet, t)

        return Watched()

    def stopped(self) -> None:
        """The station's end-of-mission hook: nothing to stop."""
