"""Quadrotors: parameters (Iris, CF2X presets), batched rigid-body dynamics, PX4-style cascade.

Frames: world ENU, body FLU, quaternions scalar first (:mod:`flocking.quad.rotation`).
"""

from flocking.quad.params import CF2X, IRIS, PRESETS, QuadParams, preset
from flocking.quad.state import QuadState, hover_state

__all__ = ["CF2X", "IRIS", "PRESETS", "QuadParams", "QuadState", "hover_state", "preset"]
