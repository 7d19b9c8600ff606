"""Flocking laws behind one interface, and the explicit registry that names them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from flocking.algorithms.base import FlockingLaw
from flocking.algorithms.fmoa import FMOA, FMOAParams
from flocking.algorithms.fmoa_cases import Case
from flocking.algorithms.olfati_saber import OlfatiSaber
from flocking.algorithms.params import OlfatiSaberParams, ParameterError


@dataclass(frozen=True)
class AlgorithmEntry:
    """How to build a law by name: its parameter class and a constructor."""

    params_class: type
    build: Callable[[Any], FlockingLaw]
    summary: str


ALGORITHMS: dict[str, AlgorithmEntry] = {
    "olfati-saber": AlgorithmEntry(
        OlfatiSaberParams,
        lambda prm: OlfatiSaber(prm),
        "Olfati-Saber Algorithm 3: alpha-lattice + beta-agents + gamma feedback",
    ),
    "olfati-saber-alpha": AlgorithmEntry(
        OlfatiSaberParams,
        lambda prm: OlfatiSaber(
            prm, obstacle_term=False, navigation_term=False, name="olfati-saber-alpha"
        ),
        "Olfati-Saber Algorithm 1: alpha-lattice only (free flocking)",
    ),
    "fmoa": AlgorithmEntry(
        FMOAParams, lambda prm: FMOA(prm), "FMOA (Sec. 3 of the paper) over Olfati-Saber"
    ),
}


def param_names(name: str) -> list[str]:
    """Parameter names of algorithm ``name``, in declaration order."""
    return [f.name for f in fields(ALGORITHMS[name].params_class)]


def all_param_names() -> set[str]:
    """Every parameter name any registered algorithm accepts."""
    return {p for name in ALGORITHMS for p in param_names(name)}


def make_params(name: str, values: dict[str, Any]) -> Any:
    """The parameter object of ``name`` from ``values``; keys it does not use are ignored."""
    if name not in ALGORITHMS:
        raise ParameterError(f"unknown algorithm {name!r}; choose from {', '.join(ALGORITHMS)}")
    cls = ALGORITHMS[name].params_class
    own = set(param_names(name))
    return cls(**{k: v for k, v in values.items() if k in own})


def make_law(name: str, values: dict[str, Any] | None = None) -> FlockingLaw:
    """Build the law registered as ``name`` with parameter overrides ``values``."""
    return ALGORITHMS[name].build(make_params(name, values or {}))


__all__ = [
    "ALGORITHMS",
    "FMOA",
    "Case",
    "FMOAParams",
    "FlockingLaw",
    "OlfatiSaber",
    "OlfatiSaberParams",
    "ParameterError",
    "all_param_names",
    "make_law",
    "make_params",
    "param_names",
]
