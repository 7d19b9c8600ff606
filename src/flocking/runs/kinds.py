"""Kinds of run other than a flocking run, registered by the wings that make them.

The flocking engine's runs are the default. A wing whose scenarios are of another kind (the
formation wing: :mod:`flocking.formation.compare`) registers a :class:`RunKind` when it is
imported, so that ``flocking compare``, ``sweep`` and ``animate`` can hand its scenarios to it
without the lower floors importing the wing (the import rule of ``docs/design/layout.md``).

The kinds are kept in the package's one registry, :mod:`flocking.base.plugins`, as
``"run-kind:<name>"``; the top floor (``flocking/__init__.py``) names the module that registers
each, so a kind is found on first use also where its wing was never imported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flocking.base import plugins


@dataclass(frozen=True)
class RunKind:
    """One kind of run and what the commands need of it.

    Attributes
    ----------
    name : str
        The kind's name, e.g. ``"formation"``.
    claims : callable(spec: str) -> bool
        Whether a scenario spec (a built-in name or a TOML file) is of this kind.
    laws : callable() -> tuple of str
        The algorithm names its comparisons take (``--algorithms``).
    compare : callable
        ``compare(specs, laws, seeds, folder, overrides, workers, scheduler, quiet,
        grid_points=None) -> int``: a whole ``flocking compare`` or ``sweep`` of its scenarios,
        written into ``folder``; returns the exit code.
    load_run : callable(run_dir: Path) -> tuple
        ``(obstacles, trajectory, spacing [m], tolerance [m])`` of a recorded run, for
        ``flocking animate``.
    """

    name: str
    claims: Callable[[str], bool]
    laws: Callable[[], tuple[str, ...]]
    compare: Callable[..., int]
    load_run: Callable[[Path], tuple[Any, Any, float, float]]


#: the prefix of the run kinds' names in :mod:`flocking.base.plugins`
PREFIX = "run-kind:"


def register(kind: RunKind) -> RunKind:
    """Add (or replace) the run kind ``kind.name``."""
    plugins.register(PREFIX + kind.name, kind)
    return kind


def registered() -> tuple[RunKind, ...]:
    """Every registered kind (its provider imported first), in registration order."""
    return tuple(plugins.registered(PREFIX).values())


def kind_of(spec: str) -> RunKind | None:
    """The registered kind that claims ``spec``, or None for a flocking scenario."""
    return next((k for k in registered() if k.claims(spec)), None)


def kinds_of(specs: Sequence[str]) -> set[str | None]:
    """The kind names (None: flocking) of ``specs``, to refuse a mix."""
    return {k.name if (k := kind_of(s)) is not None else None for s in specs}


__all__ = ["RunKind", "kind_of", "kinds_of", "register", "registered"]
