"""The package's version, read once from its installed metadata."""

from __future__ import annotations

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("flocking")
except _metadata.PackageNotFoundError:  # a source tree on PYTHONPATH, never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
