"""flocking: multi-agent flocking with obstacle avoidance (Olfati-Saber 2006 and FMOA)."""

__version__ = "0.1.0"
