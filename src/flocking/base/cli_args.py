"""Argparse value types that state their allowed range: a bad value is refused by the parser
as one line naming the flag and the range (``flocking: error: sitl: argument --count: an
integer in 1..255, got '0'``), exit code 2, before the command starts.

Each function returns a converter for ``add_argument(type=...)``; the converter's ``range``
attribute is the text the help shows (see :func:`help_range`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any


def _named(fn: Callable[[str], Any], words: str, name: str) -> Callable[[str], Any]:
    fn.range = words  # type: ignore[attr-defined]
    fn.__name__ = name  # argparse names the type in its own messages
    return fn


def integer(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An integer in ``lo..hi`` (either end open when None)."""
    words = _int_words(lo, hi)

    def convert(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{words}, got {text!r}") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"{words}, got {v}")
        return v

    return _named(convert, words, "integer")


def _int_words(lo: int | None, hi: int | None) -> str:
    if lo is not None and hi is not None:
        return f"an integer in {lo}..{hi}"
    if lo is not None:
        return f"an integer >= {lo}"
    if hi is not None:
        return f"an integer <= {hi}"
    return "an integer"


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Callable[[str], float]:
    """A finite number in ``[lo, hi]`` (``(lo`` / ``hi)`` when open; an end is unbounded when
    None). NaN and infinities are refused."""
    words = _float_words(lo, hi, lo_open, hi_open)

    def convert(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{words}, got {text!r}") from None
        bad = not math.isfinite(v)
        bad |= lo is not None and (v <= lo if lo_open else v < lo)
        bad |= hi is not None and (v >= hi if hi_open else v > hi)
        if bad:
            raise argparse.ArgumentTypeError(f"{words}, got {text!r}")
        return v

    return _named(convert, words, "number")


def _float_words(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"a number {'<' if hi_open else '<='} {hi:g}"
    return "a finite number"


def numbers(count: int, metavar: str, lo=None, hi=None) -> Callable[[str], tuple[float, ...]]:
    """``count`` finite numbers separated by commas (e.g. ``X,Y``), each in ``[lo, hi]``."""
    words = f"{metavar}: {count} finite numbers separated by commas"
    each = number(lo, hi)

    def convert(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        if len(parts) != count:
            raise argparse.ArgumentTypeError(f"{words}, got {text!r}")
        try:
            return tuple(each(p.strip()) for p in parts)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"{words}, got {text!r}") from None

    return _named(convert, words, "numbers")


def help_range(convert: Callable[[str], Any]) -> str:
    """The allowed range a converter of this module states (for help texts)."""
    return getattr(convert, "range", "")
