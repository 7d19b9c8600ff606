"""Append-only, crash-tolerant store of finished runs (``runs.jsonl``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from flocking.base.errors import FlockingError

__all__ = ["RunStore", "StoreError", "encode_row"]

RUNS_FILENAME = "runs.jsonl"


class StoreError(FlockingError, OSError):
    """``runs.jsonl`` cannot be read or written (e.g. it is a directory)."""


def _strict(obj: Any) -> Any:
    """Strict-JSON form: non-finite floats become None, numpy values become Python ones."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_strict(v) for v in obj]
    if obj is None or isinstance(obj, str | int | bool):
        return obj
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):
        return _strict(tolist())
    raise TypeError(f"value of type {type(obj).__name__} is not JSON-serialisable")


def encode_row(row: Mapping[str, Any]) -> bytes:
    r"""Encode one row as a single JSON line.

    Parameters
    ----------
    row : Mapping
        Flat row; values must be JSON-serialisable (numpy scalars and arrays are
        converted with ``tolist``). NaN and infinity are written as ``null``, so that
        every line is strict JSON (RFC 8259) that any parser accepts.

    Returns
    -------
    bytes
        ASCII-only JSON text terminated by ``\n``.

    Raises
    ------
    TypeError
        If a value cannot be serialised.
    """
    return (json.dumps(_strict(dict(row)), allow_nan=False) + "\n").encode("ascii")


class RunStore:
    """Directory holding one JSON line per finished run in ``runs.jsonl``.

    Every :meth:`append` is a single ``write`` on a file opened with ``O_APPEND``,
    followed by ``fsync``, so a killed process loses at most the line being
    written. A truncated or otherwise unparsable line is ignored on read, and the
    next append starts on a fresh line so it is never glued to the broken one.

    Parameters
    ----------
    directory : str or os.PathLike
        Store directory; created if missing.

    Attributes
    ----------
    directory : pathlib.Path
        The store directory.
    path : pathlib.Path
        The ``runs.jsonl`` file.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / RUNS_FILENAME

    def __repr__(self) -> str:
        return f"RunStore({str(self.directory)!r})"

    def append(self, row: Mapping[str, Any]) -> None:
        """Append one row durably (written, flushed and fsync'ed).

        Parameters
        ----------
        row : Mapping
            Row with at least an ``"id"`` key.

        Raises
        ------
        TypeError
            If the row is not JSON-serialisable; nothing is written then.
        ValueError
            If the row has no string ``"id"``.
        """
        if not isinstance(row.get("id"), str):
            raise ValueError("a stored row needs a string 'id'")
        data = encode_row(row)
        created = not self.path.exists()
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o666)
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        try:
            size = os.fstat(fd).st_size
            if size and os.pread(fd, 1, size - 1) != b"\n":
                data = b"\n" + data  # a previous writer died mid-line
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        if created:
            self._fsync_directory()

    def _fsync_directory(self) -> None:
        try:
            dir_fd = os.open(self.directory, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(dir_fd)
        except OSError:
            pass
        finally:
            os.close(dir_fd)

    def history(self) -> list[dict[str, Any]]:
        """All parsable rows in file order, including superseded ones.

        Returns
        -------
        list of dict
            Rows as written; lines that fail to parse (e.g. a truncated last line
            from a killed process) or lack a string ``"id"`` are skipped.
        """
        try:
            raw = self.path.read_bytes()
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise StoreError(f"{self.path}: cannot read: {exc.strerror or exc}") from None
        out = []
        for line in raw.split(b"\n"):
            if not line.strip():
                continue
            try:
                row = json.loads(line.decode("utf-8", errors="replace"))
            except ValueError:
                continue
            if isinstance(row, dict) and isinstance(row.get("id"), str):
                out.append(row)
        return out

    def rows_by_id(self) -> dict[str, dict[str, Any]]:
        """Latest stored row per id.

        Returns
        -------
        dict
            ``{id: row}``, where the last write of an id wins; ordered by first
            appearance of each id.
        """
        latest: dict[str, dict[str, Any]] = {}
        for row in self.history():
            latest[row["id"]] = row
        return latest

    def rows(self) -> list[dict[str, Any]]:
        """All stored rows, one per id (the last write per id wins).

        Returns
        -------
        list of dict
        """
        return list(self.rows_by_id().values())

    def done_ids(self, *, include_failed: bool = False) -> set[str]:
        """Ids whose latest stored row has status ``"ok"``.

        Parameters
        ----------
        include_failed : bool, default False
            Also include ids whose latest row has status ``"failed"``.

        Returns
        -------
        set of str
        """
        wanted = {"ok", "failed"} if include_failed else {"ok"}
        return {rid for rid, row in self.rows_by_id().items() if row.get("status") in wanted}
