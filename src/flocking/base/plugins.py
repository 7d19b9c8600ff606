"""Optional parts that a lower floor uses without importing them (the import rule of
``docs/design/layout.md``): the one registry of the package.

A higher room registers an object under a name (:func:`register`) when it is imported; the top
floor (``flocking/__init__.py``, imported before any ``flocking.*`` module, in every process)
names with :func:`provide` the module that registers each name, so that :func:`get` can import
it on first use, also in a worker process that never imported the higher room itself.

Two uses: one object a lower floor asks for by its name (``"guidance"``, the navigation room's
planner, asked for by the scenario build), and a family of objects under one prefix that a
lower floor goes through (:func:`registered`; the run kinds of :mod:`flocking.runs.kinds`,
``"run-kind:<name>"``). Why one registry: ``docs/design/decisions/run-kind-registry.md``.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_PROVIDERS: dict[str, str] = {}
_REGISTERED: dict[str, Any] = {}


def provide(name: str, module: str) -> None:
    """Name ``module`` as the one whose import registers ``name`` (the first naming stays)."""
    _PROVIDERS.setdefault(name, module)


def register(name: str, obj: Any) -> Any:
    """Register (or replace) ``obj`` under ``name``; returns ``obj``."""
    _REGISTERED[name] = obj
    return obj


def get(name: str) -> Any | None:
    """The object registered under ``name``, importing its provider first; None when none."""
    if name not in _REGISTERED and name in _PROVIDERS:
        import_module(_PROVIDERS[name])
    return _REGISTERED.get(name)


def registered(prefix: str) -> dict[str, Any]:
    """Every object whose name starts with ``prefix``, by name in registration order, after
    importing the providers of such names that have not registered yet."""
    for name, module in list(_PROVIDERS.items()):
        if name.startswith(prefix) and name not in _REGISTERED:
            import_module(module)
    return {name: obj for name, obj in _REGISTERED.items() if name.startswith(prefix)}


__all__ = ["get", "provide", "register", "registered"]
