"""The runs floor: a scenario run end to end (runner), its folder on disk (io), its figures
(plots), the kinds of run other wings register, and the ``run`` command."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "RunResult": "flocking.runs.runner",
    "run_scenario": "flocking.runs.runner",
    "save_run": "flocking.runs.io",
    "load_run": "flocking.runs.io",
    "load_trajectory": "flocking.runs.io",
    "save_trajectory": "flocking.runs.io",
    "write_json": "flocking.runs.io",
    "snapshot_figure": "flocking.runs.plots",
    "panels_figure": "flocking.runs.plots",
    "animate": "flocking.runs.plots",
    "RunKind": "flocking.runs.kinds",
    "kind_of": "flocking.runs.kinds",
    "register": "flocking.runs.kinds",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
