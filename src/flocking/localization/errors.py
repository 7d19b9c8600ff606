"""Exception raised for input the localization code cannot turn into a position."""

from __future__ import annotations

from flocking.base.errors import FlockingError

__all__ = ["LocalizationError"]


class LocalizationError(FlockingError):
    """Bad or degenerate localization input (too few ranges, NaN, coplanar nodes, bad file).

    The message is always one line, so the command line can print it as is.
    """
