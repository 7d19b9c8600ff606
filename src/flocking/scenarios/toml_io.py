"""Reading scenario files and writing the resolved scenario back as TOML."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from flocking.scenarios.schema import Scenario, ScenarioError, scenario_from_dict

MAX_FILE_BYTES = 16 * 1024 * 1024  # a scenario or sweep file is a few kB; refuse anything huge


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; every failure is a one-line :class:`ScenarioError` naming the file.

    Refused: a missing path, a directory, a FIFO or a device (never opened for reading), a
    symlink loop, an unreadable file, a file over 16 MB, bytes that are not UTF-8, and text
    that is not TOML.
    """
    from flocking.base.errors import UsageError
    from flocking.base.files import read_small_text

    path = Path(path)
    try:  # never blocks on a FIFO or reads a device: regular files only
        text = read_small_text(path, MAX_FILE_BYTES)
    except UsageError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML: nested too deeply") from None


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
        return '"' + "".join(_char(c) for c in v) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r"}


def _char(c: str) -> str:
    r"""One character of a TOML basic string (control characters as ``\uXXXX``)."""
    if c in _ESCAPES:
        return _ESCAPES[c]
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04x}"
    return c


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


SCENARIO_HEADER = (
    "# Fully resolved scenario: every default filled in. `flocking run` on this file\n"
    "# reproduces the run bit for bit.\n"
)


def write_scenario(scenario: Scenario, path: Path) -> None:
    """Write the fully resolved scenario atomically; reading it back gives an equal scenario."""
    from flocking.base.atomic import write_text

    write_text(path, SCENARIO_HEADER + dumps(scenario.to_dict()))
