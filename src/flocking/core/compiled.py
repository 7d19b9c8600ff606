"""Compiled kernels of the per-step sums, and the choice between them and plain numpy.

Two backends compute the same numbers (to rounding, well within 1e-9):

- ``"numpy"``: the vectorised numpy/scipy code of :mod:`flocking.algorithms.terms`; always there.
- ``"numba"``: loops over pairs compiled by numba (the optional extra ``flocking[fast]``), with
  ``cache=True`` so that the compilation is paid once per machine, not once per run.

:func:`resolve_backend` turns a requested name (or ``None``: the environment variable
``FLOCKING_BACKEND``, else ``"auto"``) into the backend actually used; ``"auto"`` takes numba when
it can be imported and numpy otherwise.
"""

from __future__ import annotations

import importlib.util
import os
from functools import cache
from typing import Any

from flocking.base.errors import FlockingError

BACKENDS = ("numpy", "numba")
#: numba's options for every kernel: the compiled code is cached on disk (``cache=True``), so the
#: first run on a machine compiles it
JIT: dict[str, Any] = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
ENV_VAR = "FLOCKING_BACKEND"


class BackendError(FlockingError):
    """An unknown or unavailable backend was asked for."""


@cache
def numba_available() -> bool:
    """Whether numba can be imported (checked once per process)."""
    if importlib.util.find_spec("numba") is None:
        return False
    try:
        import numba  # noqa: F401
    except Exception:  # a broken install (e.g. numpy too new for it) counts as absent
        return False
    return True


def resolve_backend(name: str | None = None) -> str:
    """The backend to use: ``"numpy"`` or ``"numba"``.

    Parameters
    ----------
    name : {"auto", "numpy", "numba"} or None
        ``None`` reads ``FLOCKING_BACKEND`` (default ``"auto"``). ``"auto"`` is numba when it is
        importable, else numpy. Asking for ``"numba"`` without numba raises :class:`BackendError`.
    """
    if name is None:
        name = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
    if name == "auto":
        return "numba" if numba_available() else "numpy"
    if name not in BACKENDS:
        raise BackendError(f"unknown backend {name!r}; choose from auto, {', '.join(BACKENDS)}")
    if name == "numba" and not numba_available():
        raise BackendError("backend 'numba' asked for but numba is not importable")
    return name


__all__ = ["BACKENDS", "ENV_VAR", "JIT", "BackendError", "numba_available", "resolve_backend"]
