"""Exception raised for input the localization code cannot turn into a position."""

from __future__ import annotations

__all__ = ["LocalizationError"]


class LocalizationError(ValueError):
    """Bad or degenerate localization input (too few ranges, NaN, coplanar nodes, bad file).

    The message is always one line, so the command line can print it as is.
    """
