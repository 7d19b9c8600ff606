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
import threading
from contextlib import contextmanager, suppress
from functools import cache, wraps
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


def lock_cache(dispatcher: Any) -> Any:
    """``dispatcher`` (a numba ``njit(cache=True)`` function) with its on-disk cache read and
    written under an exclusive lock shared by every process, and returned.

    numba's cache is an index (signature -> data file) beside the data files. Two processes
    that compile different signatures of one function at once both read the old index, both
    take the same data file name and overwrite each other's entry: a later process then loads
    one signature's machine code for another and crashes (numba issues 4807 and 10128; seen
    here as segfaults when ``pytest -n 2`` or ``--workers 2`` ran on a fresh install). Under
    the lock (``fcntl.flock`` on ``<index>.lock``) each save reads the index the last one
    wrote. Without ``fcntl`` (not POSIX), or where numba's cache has another shape, it is
    returned unchanged.
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    index = getattr(cache_file, "_index_path", None)
    if cache_file is None or index is None or getattr(cache_file, "_flocking_locked", False):
        return dispatcher
    try:
        import fcntl
    except ImportError:
        return dispatcher

    @contextmanager
    def locked():
        try:
            fd = os.open(f"{index}.lock", os.O_WRONLY | os.O_CREAT, 0o666)
        except OSError:  # a cache folder we cannot write to: numba will not write there either
            yield
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # closing releases the lock

    def under_lock(method):
        @wraps(method)
        def call(*args, **kwargs):
            with locked():
                return method(*args, **kwargs)

        return call

    cache_file.save = under_lock(cache_file.save)
    cache_file.load = under_lock(cache_file.load)
    cache_file._flocking_locked = True
    compile_one = dispatcher.compile

    @wraps(compile_one)
    def compile_alone(sig):
        with _compiling(fcntl):
            return compile_one(sig)

    dispatcher.compile = compile_alone  # numba calls self.compile, for nested kernels too
    return dispatcher


_COMPILE_DEPTH = threading.local()
_COMPILE_GUARD = threading.RLock()


@contextmanager
def _compiling(fcntl: Any):
    """One compilation of flocking's kernels at a time across all processes (a lock file
    beside numba's cache, else in the temporary folder), re-entrant for the kernels a kernel
    calls. A process waiting here then finds in the cache what the other one compiled: caches
    made by processes compiling at once were seen to crash later runs even with each
    index write locked."""
    depth = getattr(_COMPILE_DEPTH, "n", 0)
    if depth:
        _COMPILE_DEPTH.n = depth + 1
        try:
            yield
        finally:
            _COMPILE_DEPTH.n = depth
        return
    with _COMPILE_GUARD:
        fd = _compile_lock_fd()
        try:
            if fd is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            _HELD[:] = [] if fd is None else [fd]
            _COMPILE_DEPTH.n = 1
            yield
        finally:
            _COMPILE_DEPTH.n = 0
            _HELD[:] = []
            if fd is not None:
                os.close(fd)  # closing releases the lock


#: the lock file held by this process's compilation, if one is under way
_HELD: list[int] = []


def _close_held_in_child() -> None:
    # a child forked while another thread compiled: its copy of the file would hold the lock
    # for good, and the guard would stay taken by a thread the child does not have
    global _COMPILE_GUARD
    for fd in _HELD:
        with suppress(OSError):
            os.close(fd)
    _HELD[:] = []
    _COMPILE_GUARD = threading.RLock()
    _COMPILE_DEPTH.n = 0


os.register_at_fork(after_in_child=_close_held_in_child)


def _compile_lock_fd() -> int | None:
    import tempfile

    folders = [os.environ.get("NUMBA_CACHE_DIR"), os.path.join(os.path.dirname(__file__),
               "__pycache__"), tempfile.gettempdir()]  # fmt: skip
    for folder in folders:
        if not folder:
            continue
        try:
            os.makedirs(folder, exist_ok=True)
            return os.open(os.path.join(folder, "flocking-compile.lock"), os.O_WRONLY | os.O_CREAT)
        except OSError:
            continue
    return None


def kernel(func: Any = None, **options: Any) -> Any:
    """``numba.njit`` with :data:`JIT` (and ``options``), its cache under :func:`lock_cache`.

    Use as ``@kernel`` or ``@kernel(parallel=True)``. Import it only where numba is present.
    """
    from numba import njit

    def make(f: Any) -> Any:
        return lock_cache(njit(**{**JIT, **options})(f))

    return make if func is None else make(func)


def inner_kernel(func: Any = None, **options: Any) -> Any:
    """``numba.njit`` with :data:`JIT` (and ``options``) but no cache of its own on disk: for a
    kernel that only other kernels call.

    numba's on-disk cache breaks when a caller compiled now (a cache miss: a new signature)
    links a callee that this process loaded from the cache: the caller's saved machine code
    then crashes the next process that loads it (reproduced here with the loop kernel and
    its helpers: a segfault on the third run; the same mechanism is reported against numba's
    caching in QuantEcon.py issue 944). A callee with no cache of its own is compiled with
    every caller that needs it, so each caller's cache entry is made in one piece. Use as
    ``@inner_kernel`` or ``@inner_kernel(parallel=True)``.
    """
    from numba import njit

    def make(f: Any) -> Any:
        return njit(**{**JIT, **options, "cache": False})(f)

    return make if func is None else make(func)


def inner_copy(dispatcher: Any) -> Any:
    """An :func:`inner_kernel` of ``dispatcher``'s Python function, with its options: the
    uncached twin through which other kernels call a kernel that Python calls too."""
    options = {k: v for k, v in dispatcher.targetoptions.items() if k not in ("cache", "nopython")}
    return inner_kernel(dispatcher.py_func, **options)


__all__ = [
    "BACKENDS",
    "ENV_VAR",
    "JIT",
    "BackendError",
    "inner_copy",
    "inner_kernel",
    "kernel",
    "lock_cache",
    "numba_available",
    "resolve_backend",
]
