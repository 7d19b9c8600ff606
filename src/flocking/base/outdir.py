"""Output folders and files: checked before any work, created, locked, rolled back on refusal.

:func:`check_out_dir` and :func:`check_out_file` only look (nothing is created), so a bad
``--out`` is refused before a simulation is spent. :func:`writing_folder` then creates the
folder, takes an exclusive lock on it (a second ``flocking`` process writing into the same
folder is refused at once; the lock goes away with the process, even after ``kill -9``), removes
temporary files an interrupted writer left, and removes the completion marker until the command
writes it again. If the command fails before writing anything, the folders it created are
removed again.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from flocking.base.errors import UsageError

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; a second writer is not detected there
    fcntl = None  # type: ignore[assignment]

BUSY = (
    "another flocking process is writing into this folder; wait for it to end or choose "
    "another folder"
)

COMPLETE = "complete.json"  # the completion marker, written last


def _path(text: object, flag: str) -> Path:
    if text is None or not str(text).strip():
        raise UsageError(flag, "empty; give a path")
    p = Path(str(text))
    try:
        p.exists()
    except (OSError, ValueError) as exc:
        raise UsageError(f"{flag} {text!r}", f"not a usable path ({exc})") from None
    return p


def _nearest_existing(p: Path) -> Path:
    q = p.absolute()
    while not q.exists() and not q.is_symlink():
        q = q.parent
    return q


def _check_parent(p: Path, flag: str, start: Path) -> None:
    anc = _nearest_existing(start)
    if not anc.is_dir():
        raise UsageError(f"{flag} {p}", f"{anc} is a file, not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {p}", f"cannot write into {anc} (permission denied)")


def check_out_dir(text: object, flag: str = "--out") -> Path:
    """The output folder ``text`` after checking it can be one (it is not created).

    Raises
    ------
    UsageError
        Empty, an existing file, a path under a file, or under a folder that is not writable.
    """
    p = _path(text, flag)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {p}", "exists and is not a folder")
    _check_parent(p, flag, p)
    return p


def check_out_file(text: object, flag: str = "--out", suffixes: tuple[str, ...] = ()) -> Path:
    """The output file ``text`` after checking it can be written (nothing is created).

    Raises
    ------
    UsageError
        Empty, an existing folder, a wrong suffix, a path under a file or an unwritable folder.
    """
    p = _path(text, flag)
    if p.is_dir():
        raise UsageError(f"{flag} {p}", "is a folder; give a file name")
    if suffixes and p.suffix.lower() not in suffixes:
        raise UsageError(f"{flag} {p}", f"must end in {' or '.join(suffixes)}")
    _check_parent(p, flag, p.parent)
    return p


def _missing_dirs(p: Path) -> list[Path]:
    missing = []
    q = p.absolute()
    while not q.exists():
        missing.append(q)
        q = q.parent
    return missing


@contextlib.contextmanager
def folder_lock(folder: Path, flag: str = "--out") -> Iterator[None]:
    """Hold an exclusive, non-blocking ``flock`` on ``folder`` (refuse if another holds it)."""
    if fcntl is None:
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UsageError(f"{flag} {folder}", BUSY) from None
        except OSError:
            pass  # a file system without locks: carry on unlocked, as on Windows
        yield
    finally:
        os.close(fd)


def check_not_busy(folder: Path, flag: str = "--out") -> None:
    """Refuse at once when another process holds ``folder``'s lock (nothing is created; a
    folder that does not exist yet is not busy). For a command that takes the lock only
    later, after checks that need time (a ground station's preflight)."""
    if fcntl is None or not Path(folder).is_dir():
        return
    with folder_lock(Path(folder), flag):
        pass


def _is_empty(folder: Path) -> bool:
    try:
        return not any(os.scandir(folder))
    except OSError:
        return False


def begin_folder(out: Path) -> None:
    """Mark ``out`` as being written: remove its completion marker (see the module doc)."""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(Path(out) / COMPLETE)


@contextlib.contextmanager
def writing_folder(folder: Path, flag: str = "--out", sub: tuple[str, ...] = ()) -> Iterator[Path]:
    """Create, lock and prepare ``folder`` for writing (see the module doc).

    Parameters
    ----------
    folder : Path
    flag : str
        Named in errors.
    sub : tuple of str
        Subfolders whose leftovers (temporary files) are cleaned too, e.g. ``("runs",)`` cleans
        every ``runs/*/``.
    """
    from flocking.base.atomic import remove_stale_temporaries

    folder = Path(folder)
    created = _missing_dirs(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{flag} {folder}", f"cannot create: {exc.strerror or exc}") from None
    try:
        with folder_lock(folder, flag):
            remove_stale_temporaries(folder)
            for name in sub:
                parent = folder / name
                if parent.is_dir():
                    for child in parent.iterdir():
                        if child.is_dir():
                            remove_stale_temporaries(child)
            begin_folder(folder)
            yield folder
    except BaseException:
        for d in created:  # innermost first
            if d.is_dir() and _is_empty(d):
                with contextlib.suppress(OSError):
                    d.rmdir()
        raise
