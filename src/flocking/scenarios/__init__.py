"""Scenario files: the TOML format, its validation, and the built-in scenarios."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from flocking.scenarios.build import RunSetup, build_run, build_world
from flocking.scenarios.overrides import apply_overrides
from flocking.scenarios.schema import Scenario, ScenarioError, scenario_from_dict
from flocking.scenarios.toml_io import dumps, read_toml, write_scenario

BUILTIN_DIR = "builtin"


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with the package."""
    folder = resources.files("flocking.scenarios") / BUILTIN_DIR
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def scenario_source(spec: str) -> tuple[dict, str]:
    """The raw TOML dictionary and a source label for a built-in name or a file path.

    Raises
    ------
    ScenarioError
        One line naming the path: empty, missing, a directory, unreadable, not UTF-8, not TOML.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ScenarioError(f"scenario {spec!r}: empty; give a built-in name or a TOML file")
    if spec in builtin_names():
        ref = resources.files("flocking.scenarios") / BUILTIN_DIR / f"{spec}.toml"
        with resources.as_file(ref) as path:
            return read_toml(Path(path)), f"{spec} (built-in)"
    path = Path(spec)
    try:
        exists = path.exists()
    except (OSError, ValueError) as exc:  # embedded NUL byte, a name too long
        raise ScenarioError(f"{spec!r}: not a usable path ({exc})") from None
    if not exists:
        raise ScenarioError(
            f"{spec}: neither a file nor a built-in scenario ({', '.join(builtin_names())})"
        )
    return read_toml(path), str(path)


def load_scenario(
    spec: str,
    overrides: list[str] | None = None,
    algorithm: str | None = None,
    seed: int | None = None,
) -> Scenario:
    """Load a built-in scenario or a file, apply ``--set`` overrides, algorithm and seed.

    See :func:`flocking.scenarios.resolve.resolve_scenario` (which also checks that the run can
    start) for how derived parameters are recomputed and which source an error names.

    Raises
    ------
    ScenarioError
        One line naming the source, the key and what is wrong.
    """
    from flocking.scenarios.resolve import resolve_scenario, set_overrides

    items = set_overrides(overrides or [])
    return resolve_scenario(spec, items, algorithm=algorithm, seed=seed, check=False)


__all__ = [
    "RunSetup",
    "Scenario",
    "ScenarioError",
    "apply_overrides",
    "build_run",
    "build_world",
    "builtin_names",
    "dumps",
    "load_scenario",
    "scenario_from_dict",
    "scenario_source",
    "write_scenario",
]
