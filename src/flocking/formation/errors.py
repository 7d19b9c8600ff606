"""The error raised for an invalid formation specification or assignment input."""

from __future__ import annotations


class FormationError(ValueError):
    """A formation input outside its domain; the message names the offending key first."""
