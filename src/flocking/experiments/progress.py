"""Progress reporting for sweeps: the update record and a plain stderr progress bar."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

__all__ = ["ProgressBar", "ProgressUpdate", "format_duration"]


@dataclass(frozen=True)
class ProgressUpdate:
    """State of a sweep, passed to progress callbacks.

    Attributes
    ----------
    done : int
        Tasks with a stored result, including those resumed from the store.
    total : int
        Tasks in the sweep.
    failed : int
        Tasks among ``done`` whose status is ``"failed"``.
    resumed : int
        Tasks that were already in the store when the sweep started.
    elapsed_s : float
        Wall-clock seconds since the sweep started.
    finished : bool
        True for the last update of a sweep (also sent when it is interrupted).
    """

    done: int
    total: int
    failed: int
    resumed: int
    elapsed_s: float
    finished: bool = False

    @property
    def eta_s(self) -> float:
        """Estimated seconds left, from the rate of runs finished in this session.

        Returns
        -------
        float
            0 when nothing is left, NaN while no run of this session has finished.
        """
        remaining = self.total - self.done
        if remaining <= 0:
            return 0.0
        new = self.done - self.resumed
        if new <= 0 or self.elapsed_s <= 0:
            return math.nan
        return self.elapsed_s / new * remaining


def format_duration(seconds: float) -> str:
    """Format seconds as ``M:SS`` or ``H:MM:SS`` (``?`` if unknown).

    Parameters
    ----------
    seconds : float

    Returns
    -------
    str
    """
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    total = round(seconds)
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}:{minutes:02d}:{secs:02d}"
    return f"{minutes}:{secs:02d}"


class ProgressBar:
    r"""Callable progress reporter writing to a text stream (stderr by default).

    On a terminal the line is redrawn in place with ``\r``; otherwise (logs, CI)
    one line is printed at most every ``interval_s`` seconds, plus the first and
    the last update.

    Parameters
    ----------
    stream : TextIO, optional
        Output stream; ``sys.stderr`` at the time of each call if omitted.
    interval_s : float, default 5.0
        Minimum seconds between lines when the stream is not a terminal.
    width : int, default 24
        Width of the bar in characters (terminal mode).
    clock : callable, default time.monotonic
        Time source, injectable for tests.
    """

    def __init__(
        self,
        stream: TextIO | None = None,
        *,
        interval_s: float = 5.0,
        width: int = 24,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._stream = stream
        self.interval_s = interval_s
        self.width = width
        self._clock = clock
        self._last_emit: float | None = None
        self._last_len = 0

    @property
    def stream(self) -> TextIO:
        """The output stream."""
        return self._stream if self._stream is not None else sys.stderr

    def _is_tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        try:
            return bool(isatty()) if callable(isatty) else False
        except (ValueError, OSError):
            return False

    def render(self, update: ProgressUpdate, *, bar: bool) -> str:
        r"""Text of one progress line (without ``\r`` or newline).

        Parameters
        ----------
        update : ProgressUpdate
        bar : bool
            Prefix a ``[####....]`` bar.

        Returns
        -------
        str
        """
        parts = []
        if bar:
            frac = update.done / update.total if update.total else 1.0
            filled = min(self.width, int(frac * self.width))
            parts.append("[" + "#" * filled + "." * (self.width - filled) + "]")
        parts.append(f"runs {update.done}/{update.total}")
        text = " ".join(parts)
        text += f" | {update.failed} failed"
        text += f" | elapsed {format_duration(update.elapsed_s)}"
        text += f" | left ~{format_duration(update.eta_s)}"
        return text

    def __call__(self, update: ProgressUpdate) -> None:
        """Report one update.

        Parameters
        ----------
        update : ProgressUpdate
        """
        now = self._clock()
        tty = self._is_tty()
        min_gap = 0.1 if tty else self.interval_s
        first = self._last_emit is None
        if not (first or update.finished or now - self._last_emit >= min_gap):
            return
        self._last_emit = now
        text = self.render(update, bar=tty)
        stream = self.stream
        if tty:
            pad = " " * max(0, self._last_len - len(text))
            self._last_len = len(text)
            stream.write("\r" + text + pad + ("\n" if update.finished else ""))
        else:
            stream.write(text + "\n")
        stream.flush()
