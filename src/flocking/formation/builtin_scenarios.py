"""The formation scenarios shipped with the package, and loading a scenario by name or file."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from flocking.formation.scenario import FormationScenario, formation_from_dict
from flocking.scenarios.overrides import apply_overrides
from flocking.scenarios.schema import ScenarioError
from flocking.scenarios.toml_io import read_toml

BUILTIN_DIR = "builtin"


def builtin_formations() -> list[str]:
    """Names of the built-in formation scenarios."""
    folder = resources.files("flocking.formation") / BUILTIN_DIR
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_formation(
    spec: str, overrides: list[str] | None = None, seed: int | None = None
) -> FormationScenario:
    """A built-in formation scenario or a TOML file, with ``--set`` overrides and a seed.

    Raises
    ------
    ScenarioError
        One line naming the source, the key and what is wrong.
    """
    if spec in builtin_formations():
        ref = resources.files("flocking.formation") / BUILTIN_DIR / f"{spec}.toml"
        with resources.as_file(ref) as path:
            raw, source = read_toml(Path(path)), f"{spec} (built-in)"
    else:
        path = Path(spec)
        if not path.is_file():
            raise ScenarioError(
                f"{spec}: neither a file nor a built-in formation "
                f"({', '.join(builtin_formations())})"
            )
        raw, source = read_toml(path), str(path)
    if seed is not None:
        raw = {**raw, "seed": seed}
    raw = apply_overrides(raw, list(overrides or []), source)
    return formation_from_dict(raw, source)
