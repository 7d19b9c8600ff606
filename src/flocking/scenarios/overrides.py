"""``--set key=value`` overrides, applied to the scenario dictionary before validation."""

from __future__ import annotations

import copy
import tomllib
from typing import Any

from flocking.algorithms import all_param_names
from flocking.scenarios.schema import ScenarioError


def parse_value(text: str) -> Any:
    """A TOML value (``3``, ``0.5``, ``[1, 2]``, ``true``, ``"x"``); anything else is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(d: dict[str, Any], items: list[str], source: str) -> dict[str, Any]:
    """A copy of ``d`` with each ``KEY=VALUE`` set; a bare parameter name means ``params.KEY``.

    ``KEY`` is dotted (``agents.count``, ``simulation.dt``, ``params.c1_alpha``).
    """
    out = copy.deepcopy(d)
    for item in items:
        if "=" not in item:
            raise ScenarioError(f"{source}: --set {item}: expected KEY=VALUE")
        key, text = item.split("=", 1)
        key = key.strip()
        if "." not in key and key in all_param_names():
            key = f"params.{key}"
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"{source}: --set {key}: {part} is not a table")
        node[parts[-1]] = parse_value(text.strip())
    return out
