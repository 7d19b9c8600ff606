"""Module paths that moved in 0.2 (the floors of ``docs/design/layout.md``) and that the README
showed users: each old path still imports, as the new module, with a ``DeprecationWarning``,
until 0.3. Import from :mod:`flocking` (the public API) instead. Attributes renamed in 0.2
(:class:`renamed`) work the same way under their old names."""

from __future__ import annotations

import importlib
import sys
import warnings
from types import ModuleType

#: old path -> new path, for the modules users were shown
MOVED = {
    "flocking.runner": "flocking.runs.runner",
    "flocking.obstacles": "flocking.model.obstacles",
    "flocking.simulation": "flocking.engine.simulation",
    "flocking.world": "flocking.model.world",
    "flocking.gcs.autopilot": "flocking.sitl.autopilot",
    "flocking.gcs.sim_vehicle": "flocking.sitl.sim_vehicle",
}
REMOVED_IN = "0.3"


def alias(old: str) -> ModuleType:
    """Import ``MOVED[old]``, warn once that ``old`` moved, and stand it in for ``old``.

    A shim module at the old path calls this as its only statement, with its ``__name__``.
    """
    new = MOVED[old]
    warnings.warn(
        f"{old} moved to {new} (or import from `flocking`); the old path goes in {REMOVED_IN}",
        DeprecationWarning,
        stacklevel=3,
    )
    module = importlib.import_module(new)
    sys.modules[old] = module
    return module


class renamed:
    """An attribute under its old name: reads and writes go to ``new``, with a
    ``DeprecationWarning`` (until :data:`REMOVED_IN`).

    ``p = renamed("q")`` in a class body makes ``obj.p`` stand for ``obj.q``.

    Parameters
    ----------
    new : str
        The attribute's name now.
    """

    def __init__(self, new: str):
        self.new = new
        self.old = "?"

    def __set_name__(self, owner: type, name: str) -> None:
        self.old = f"{owner.__name__}.{name}"

    def _warn(self) -> None:
        warnings.warn(
            f"{self.old} is now .{self.new}; the old name goes in {REMOVED_IN}",
            DeprecationWarning,
            stacklevel=3,
        )

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        self._warn()
        return getattr(obj, self.new)

    def __set__(self, obj, value) -> None:
        self._warn()
        setattr(obj, self.new, value)


__all__ = ["MOVED", "REMOVED_IN", "alias", "renamed"]
