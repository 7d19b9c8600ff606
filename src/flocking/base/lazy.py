"""Names of a package imported on first use (PEP 562), so that importing a wing, or the command
line's ``--help``, does not import the whole engine."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any


def lazy_names(
    package: str, where: dict[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package`` for the names of ``where``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    where : dict
        Public name -> module that defines it (absolute, or relative to ``package`` when it
        starts with a dot).
    namespace : dict
        The package's ``globals()``: a name is cached there once imported.

    Returns
    -------
    (getattr, dir)
        To assign to the package's ``__getattr__`` and ``__dir__``.
    """

    def __getattr__(name: str) -> Any:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = where[name]
        value = getattr(import_module(module, package if module.startswith(".") else None), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__


__all__ = ["lazy_names"]
