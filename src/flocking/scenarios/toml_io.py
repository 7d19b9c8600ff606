"""Reading scenario files and writing the resolved scenario back as TOML."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from flocking.scenarios.schema import Scenario, ScenarioError, scenario_from_dict


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; errors become :class:`ScenarioError` naming the file."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None


def load_file(path: Path) -> Scenario:
    """Read and validate a scenario file."""
    return scenario_from_dict(read_toml(path), str(path))


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            raise ValueError(f"cannot write {v} to a scenario")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(d: dict[str, Any]) -> str:
    """TOML text for a scenario-shaped dictionary (scalars, lists, tables, arrays of tables)."""
    lines: list[str] = []

    def emit_table(prefix: str, table: dict[str, Any]) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and not _aot(v)}
        if prefix and (scalars or not table):
            lines.append(f"\n[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{k} = {_value(v)}")
        for k, v in table.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                emit_table(name, v)
            elif _aot(v):
                for item in v:
                    lines.append(f"\n[[{name}]]")
                    for kk, vv in item.items():
                        lines.append(f"{kk} = {_value(vv)}")

    emit_table("", d)
    return "\n".join(lines).lstrip("\n") + "\n"


def _aot(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def write_scenario(scenario: Scenario, path: Path) -> None:
    """Write the fully resolved scenario; reading it back gives an equal :class:`Scenario`."""
    Path(path).write_text(
        "# Fully resolved scenario: every default filled in. `flocking run` on this file\n"
        "# reproduces the run bit for bit.\n" + dumps(scenario.to_dict())
    )
