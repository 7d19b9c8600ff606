"""flocking: multi-agent flocking with obstacle avoidance (Olfati-Saber 2006 and FMOA)."""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("flocking")
except _metadata.PackageNotFoundError:  # a source tree on PYTHONPATH, never installed
    __version__ = "0.0.0+unknown"
