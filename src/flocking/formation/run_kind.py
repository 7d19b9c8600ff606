"""The formation wing's kind of run, registered with :mod:`flocking.runs.kinds` when the wing is
imported, so that ``flocking compare``, ``sweep`` and ``animate`` hand formation scenarios to
:mod:`flocking.formation.compare`. Everything heavy is imported on first use."""

from __future__ import annotations

from pathlib import Path

from flocking.runs.kinds import RunKind, register


def _claims(spec: str) -> bool:
    from flocking.formation.compare import is_formation_spec

    return is_formation_spec(spec)


def _laws() -> tuple[str, ...]:
    from flocking.formation.guidance import LAWS

    return tuple(LAWS)


def _compare(*args, **kwargs) -> int:
    from flocking.formation.compare import compare_formations_command

    return compare_formations_command(*args, **kwargs)


def _load_run(run_dir: Path):
    from flocking.formation.io import load_formation_run

    return load_formation_run(Path(run_dir))


#: the registered kind
FORMATION_RUNS = register(RunKind("formation", _claims, _laws, _compare, _load_run))

__all__ = ["FORMATION_RUNS"]
