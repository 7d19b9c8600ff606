"""Kinds of run other than a flocking run, registered by the wings that make them.

The flocking engine's runs are the default. A wing whose scenarios are of another kind (the
formation wing: :mod:`flocking.formation.compare`) registers a :class:`RunKind` when it is
imported, so that ``flocking compare``, ``sweep`` and ``animate`` can hand its scenarios to it
without the lower floors importing the wing (the import rule of ``docs/design/layout.md``).
The command line imports every wing before it dispatches; a library caller that compares
formation scenarios imports :mod:`flocking.formation` first.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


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


_KINDS: dict[str, RunKind] = {}


def register(kind: RunKind) -> RunKind:
    """Add (or replace) the run kind ``kind.name``."""
    _KINDS[kind.name] = kind
    return kind


def registered() -> tuple[RunKind, ...]:
    """Every registered kind, in registration order."""
    return tuple(_KINDS.values())


def kind_of(spec: str) -> RunKind | None:
    """The registered kind that claims ``spec``, or None for a flocking scenario."""
    return next((k for k in _KINDS.values() if k.claims(spec)), None)


def kinds_of(specs: Sequence[str]) -> set[str | None]:
    """The kind names (None: flocking) of ``specs``, to refuse a mix."""
    return {k.name if (k := kind_of(s)) is not None else None for s in specs}


__all__ = ["RunKind", "kind_of", "kinds_of", "register", "registered"]
