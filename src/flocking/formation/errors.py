"""The error raised for an invalid formation specification or assignment input."""

from __future__ import annotations

from flocking.base.errors import FlockingError


class FormationError(FlockingError):
    """A formation input outside its domain; the message names the offending key first."""
