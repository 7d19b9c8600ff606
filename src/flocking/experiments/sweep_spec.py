"""Sweep specification files: scenarios x parameter grid x algorithms x seeds.

```toml
scenarios = ["paper", "head-on"]        # built-in names or files
algorithms = ["fmoa", "olfati-saber"]   # the last one is the baseline of the ratios
seeds = 5                               # or an explicit list [0, 1, 2]
set = ["simulation.duration=300"]       # overrides for every run (optional)

[grid]                                  # every combination is a grid point (optional)
"params.d" = [6.0, 7.0]
"params.r_safe" = [1.0, 2.0]
```
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flocking.algorithms import ALGORITHMS
from flocking.scenarios import ScenarioError
from flocking.scenarios.resolve import normalise_key
from flocking.scenarios.toml_io import read_toml

MAX_SEEDS = 10_000
MAX_GRID_POINTS = 10_000


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file: every scenario x algorithm x seed x grid point is one run.

    Attributes
    ----------
    scenarios : list of str
        Built-in names, or scenario files (relative paths taken from the sweep file's folder).
    algorithms : list of str
    seeds : list of int
        Distinct, non-negative.
    overrides : list of str
        The ``set`` list: ``"KEY=VALUE"`` overrides applied to every run.
    grid_points : list of dict
        One override mapping (normalised key -> value) per point of the ``grid`` table's product;
        ``[{}]`` when there is no grid.
    """

    scenarios: list[str]
    algorithms: list[str]
    seeds: list[int]
    overrides: list[str]
    grid_points: list[dict[str, Any]]


def load_sweep_spec(path: Path) -> SweepSpec:
    """Read and check a sweep file; errors name the file and the key."""
    d = read_toml(Path(path))
    src = str(path)
    allowed = {"scenarios", "algorithms", "seeds", "set", "grid"}
    for k in d:
        if k not in allowed:
            raise ScenarioError(f"{src}: {k}: unknown key (allowed: {', '.join(sorted(allowed))})")
    scen = d.get("scenarios")
    if not isinstance(scen, list) or not scen or not all(isinstance(s, str) for s in scen):
        raise ScenarioError(f"{src}: scenarios: must be a non-empty list of names or files")
    base = Path(path).parent
    scen = [s if not s.endswith(".toml") or Path(s).is_absolute() else str(base / s) for s in scen]
    algs = d.get("algorithms", ["fmoa", "olfati-saber"])
    if not isinstance(algs, list) or not algs:
        raise ScenarioError(f"{src}: algorithms: must be a non-empty list")
    from flocking.runs.kinds import kind_of

    kind = kind_of(scen[0]) if scen else None
    known = kind.laws() if kind is not None else tuple(ALGORITHMS)
    for a in algs:
        if not isinstance(a, str) or a not in known:
            raise ScenarioError(f"{src}: algorithms: unknown {a!r} ({', '.join(known)})")
    seeds = d.get("seeds", 5)
    if isinstance(seeds, bool) or not isinstance(seeds, (int, list)):
        raise ScenarioError(f"{src}: seeds: must be a count or a list of integers")
    if isinstance(seeds, int):
        if seeds < 1:
            raise ScenarioError(f"{src}: seeds: must be >= 1")
        if seeds > MAX_SEEDS:
            raise ScenarioError(f"{src}: seeds: at most {MAX_SEEDS}, got {seeds}")
        seeds = list(range(seeds))
    if not seeds:
        raise ScenarioError(f"{src}: seeds: an empty list runs nothing; give a count or seeds")
    if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ScenarioError(f"{src}: seeds: must be non-negative integers")
    if len(set(seeds)) != len(seeds):
        dup = next(s for s in seeds if seeds.count(s) > 1)
        raise ScenarioError(f"{src}: seeds: {dup} given twice")
    for name, values in (("scenarios", scen), ("algorithms", algs)):
        for i, v in enumerate(values):
            if v in values[:i]:
                raise ScenarioError(f"{src}: {name}: {v!r} given twice")
    sets = d.get("set", [])
    if not isinstance(sets, list) or not all(isinstance(s, str) and "=" in s for s in sets):
        raise ScenarioError(f'{src}: set: must be a list of "KEY=VALUE" strings')
    grid = d.get("grid", {})
    if not isinstance(grid, dict):
        raise ScenarioError(f"{src}: grid: must be a table of KEY = [values]")
    size = 1
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{src}: grid.{k}: must be a non-empty list of values")
        for i, x in enumerate(v):
            if any(x == y and type(x) is type(y) for y in v[:i]):
                raise ScenarioError(f"{src}: grid.{k}: {x!r} given twice")
        size *= len(v)
        if size > MAX_GRID_POINTS:
            raise ScenarioError(f"{src}: grid: more than {MAX_GRID_POINTS} grid points")
    keys = [normalise_key(k, f"{src}: grid.{k}") for k in grid]
    points = [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*grid.values())]
    return SweepSpec(scen, algs, seeds, sets, points if keys else [{}])
