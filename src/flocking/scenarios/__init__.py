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
    """The raw TOML dictionary and a source label for a built-in name or a file path."""
    if spec in builtin_names():
        ref = resources.files("flocking.scenarios") / BUILTIN_DIR / f"{spec}.toml"
        with resources.as_file(ref) as path:
            return read_toml(Path(path)), f"{spec} (built-in)"
    path = Path(spec)
    if not path.exists():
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

    Raises
    ------
    ScenarioError
        One line naming the source, the key and what is wrong.
    """
    raw, source = scenario_source(spec)
    items = list(overrides or [])
    if algorithm is not None:
        raw = {**raw, "algorithm": algorithm}
    if seed is not None:
        raw = {**raw, "seed": seed}
    raw = apply_overrides(raw, items, source)
    return scenario_from_dict(raw, source)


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
