"""Reading a small input file (a key, a layout, a scenario) safely: never blocking, bounded.

:func:`read_small` opens with ``O_NONBLOCK`` (a FIFO with no writer does not block the open),
checks that what it opened is a regular file (a FIFO, a device such as ``/dev/zero``, a socket
or a folder is refused before a byte is read), and reads at most ``limit`` bytes (a larger
file is refused). A symlink loop or a missing file is refused as one line too. Every refusal
is a :class:`~flocking.base.errors.UsageError` naming ``source``.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from flocking.base.errors import UsageError

_KINDS = {
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a folder",
}


def _problem(exc: OSError) -> str:
    if exc.errno == errno.ENOENT:
        return "no such file"
    if exc.errno == errno.ELOOP:
        return "a symlink loop"
    if exc.errno == errno.EISDIR:
        return "is a folder, not a file"
    if exc.errno == errno.EACCES:
        return "cannot read it (permission denied)"
    return f"cannot read it ({exc.strerror or exc})"


def read_small(path: str | os.PathLike[str], limit: int, source: str | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Parameters
    ----------
    path : str or PathLike
    limit : int, [bytes]
        Largest size accepted.
    source : str, optional
        Names the file in errors (default: the path), e.g. ``"--signing-key-file fleet.key"``.

    Raises
    ------
    UsageError
        Missing, a symlink loop, unreadable, not a regular file, or larger than ``limit``.
    """
    source = str(path) if source is None else source
    try:
        fd = os.open(os.fspath(path), os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise UsageError(source, _problem(exc)) from None
    except ValueError as exc:  # a NUL byte in the path
        raise UsageError(source, f"not a usable path ({exc})") from None
    try:
        kind = stat.S_IFMT(os.fstat(fd).st_mode)
        if kind != stat.S_IFREG:
            what = _KINDS.get(kind, "not a regular file")
            raise UsageError(source, f"is {what}, not a regular file")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise UsageError(source, _problem(exc)) from None
    finally:
        os.close(fd)
    if size > limit:
        raise UsageError(source, f"larger than {_size(limit)}; not the file expected here")
    return b"".join(chunks)


def read_small_text(path: str | os.PathLike[str], limit: int, source: str | None = None) -> str:
    """:func:`read_small` decoded as UTF-8 (bytes that are not UTF-8 are refused)."""
    source = str(path) if source is None else source
    data = read_small(path, limit, source)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UsageError(
            source, f"not UTF-8 text (byte {exc.start}: {data[exc.start : exc.start + 1]!r})"
        ) from None


def _size(n: int) -> str:
    if n >= 2**20:
        return f"{n // 2**20} MB"
    if n >= 2**10:
        return f"{n // 2**10} kB"
    return f"{n} bytes"


def exists_regular(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is (a symlink to) a regular file; False on any error (a loop too)."""
    try:
        return Path(path).is_file()
    except (OSError, ValueError):
        return False
