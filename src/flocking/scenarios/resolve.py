"""From what the user typed to a validated scenario: sources, overrides, derived defaults, blame.

A scenario comes from a built-in name or a file; overrides come from ``--set KEY=VALUE``, from
flags (``--algorithm``, ``--seed``, ``--record-every``), or from a sweep file's ``set`` and
``[grid]``. Each override carries the source that is named when it is the one that is wrong, so
``--set simulation.dt=-1`` is reported as ``--set simulation.dt=-1: simulation.dt: must be > 0``
and not as an error of the scenario file.

Derived parameters: a parameter whose default is computed from others (``d_prime = 0.6 d``,
``r_prime = 1.2 d_prime``, each ``c2 = 2 sqrt(c1)``) and whose value in the file equals what that
rule gives from the file's own values is treated as derived, that is as absent, before overrides
apply. So ``--set d=10`` on a resolved ``scenario.toml`` gives ``d_prime = 6`` (as it would on the
original file), while a ``d_prime`` the user set to something else is kept. Without overrides the
result is the same scenario, bit for bit.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass, fields
from typing import Any

from flocking.scenarios.schema import Scenario, ScenarioError, scenario_from_dict

__all__ = [
    "Override",
    "apply_override_list",
    "drop_derived_params",
    "parse_set",
    "resolve_raw",
    "resolve_scenario",
    "set_overrides",
]


@dataclass(frozen=True)
class Override:
    """One value to set in the scenario dictionary.

    Attributes
    ----------
    key : str
        Dotted key (``params.c1_alpha``, ``agents.count``, ``seed``).
    value : Any
        The TOML value.
    source : str
        What an error about this value names (``--set c1_alpha=4``, ``--seed``,
        ``sweep.toml: grid.params.d``).
    """

    key: str
    value: Any
    source: str


def parse_value(text: str) -> Any:
    """A TOML value (``3``, ``0.5``, ``[1, 2]``, ``true``, ``"x"``); anything else is a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return text


def _param_names() -> set[str]:
    from flocking.algorithms import all_param_names

    return all_param_names()


def normalise_key(key: str, source: str) -> str:
    """``c1_alpha`` -> ``params.c1_alpha``; refuses empty parts."""
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p.strip() for p in parts):
        raise ScenarioError(f"{source}: {key or '(empty)'}: not a KEY (e.g. agents.count)")
    if len(parts) == 1 and key in _param_names():
        return f"params.{key}"
    return ".".join(p.strip() for p in parts)


def parse_set(item: str, source: str | None = None) -> Override:
    """One ``KEY=VALUE`` string as an :class:`Override` (named ``--set ITEM`` by default)."""
    source = source or f"--set {item}"
    if not isinstance(item, str) or "=" not in item:
        raise ScenarioError(f"{source}: expected KEY=VALUE")
    key, text = item.split("=", 1)
    return Override(normalise_key(key, source), parse_value(text.strip()), source)


def set_overrides(items: list[str], source_of=None) -> list[Override]:
    """``KEY=VALUE`` strings as overrides; ``source_of(i, item)`` names each (default ``--set``)."""
    return [
        parse_set(s, None if source_of is None else source_of(i, s)) for i, s in enumerate(items)
    ]


def apply_override_list(raw: dict[str, Any], overrides: list[Override]) -> dict[str, Any]:
    """A copy of ``raw`` with every override set, in order."""
    out = copy.deepcopy(raw)
    for o in overrides:
        parts = o.key.split(".")
        node = out
        for k, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                where = ".".join(parts[: k + 1])
                raise ScenarioError(f"{o.source}: {o.key}: {where} is not a table")
        node[parts[-1]] = o.value
    return out


def drop_derived_params(raw: dict[str, Any]) -> dict[str, Any]:
    """``raw`` without the parameters whose value equals their derived default (module doc).

    Anything malformed is left as it is, for validation to report.
    """
    from flocking.algorithms import ALGORITHMS, make_params

    params = raw.get("params")
    algorithm = raw.get("algorithm", "fmoa")
    if not isinstance(params, dict) or algorithm not in ALGORITHMS:
        return raw
    derived = [f.name for f in fields(ALGORITHMS[algorithm].params_class) if f.default is None]
    kept = dict(params)
    for name in derived:
        if name not in kept:
            continue
        trial = {k: v for k, v in kept.items() if k != name}
        try:
            value = getattr(make_params(algorithm, trial), name)
        except Exception:  # malformed values: validation will say what is wrong
            return raw
        if value == kept[name]:
            kept = trial
    if len(kept) == len(params):
        return raw
    return {**raw, "params": kept}


def _check(raw: dict[str, Any], source: str, check: bool) -> Scenario:
    scenario = scenario_from_dict(raw, source)
    if check:
        from flocking.scenarios.validate import check_runnable

        check_runnable(scenario, source)
    return scenario


def _problem(exc: ScenarioError, source: str) -> str:
    text = str(exc)
    return text[len(source) + 2 :] if text.startswith(f"{source}: ") else text


def resolve_raw(
    raw: dict[str, Any], source: str, overrides: list[Override], *, check: bool = True
) -> Scenario:
    """Apply ``overrides`` to the TOML dictionary ``raw`` read from ``source`` and validate.

    Raises
    ------
    ScenarioError
        One line. If the error appears only once some override is applied, it names that
        override's source instead of the file.
    """
    base = drop_derived_params(raw)
    applied = apply_override_list(base, overrides)  # a bad KEY names its override
    try:
        return _check(applied, source, check)
    except ScenarioError as exc:
        if not overrides:
            raise
        full = _problem(exc, source)
    # the first prefix of the overrides that gives the same error names the culprit
    for k in range(len(overrides) + 1):
        try:
            _check(apply_override_list(base, overrides[:k]), source, check)
        except ScenarioError as exc:
            if _problem(exc, source) == full:
                culprit = source if k == 0 else overrides[k - 1].source
                raise ScenarioError(f"{culprit}: {full}") from None
    raise ScenarioError(f"{source}: {full}")


def resolve_scenario(
    spec: str,
    overrides: list[Override] | None = None,
    *,
    algorithm: str | None = None,
    seed: int | None = None,
    check: bool = True,
    algorithm_source: str = "--algorithm",
    seed_source: str = "--seed",
) -> Scenario:
    """Load a built-in scenario or a file, apply overrides, then algorithm and seed, validate.

    Parameters
    ----------
    spec : str
        Built-in name or TOML file.
    overrides : list of Override, optional
    algorithm, seed : optional
        Replace the scenario's (named ``algorithm_source`` / ``seed_source`` in errors).
    check : bool, default True
        Also run :func:`flocking.scenarios.validate.check_runnable` (the run can start and fits in
        memory).

    Returns
    -------
    Scenario
    """
    from flocking.scenarios import scenario_source

    raw, source = scenario_source(spec)
    items = list(overrides or [])
    if algorithm is not None:
        items.append(Override("algorithm", algorithm, algorithm_source))
    if seed is not None:
        items.append(Override("seed", seed, seed_source))
    return resolve_raw(raw, source, items, check=check)
