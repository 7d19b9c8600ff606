"""Deprecated path: see :mod:`flocking.base.moved`."""

from flocking.base.moved import alias

alias(__name__)
