"""Tiny task functions for the executor tests.

They live in their own module so worker processes (process pool, Dask workers
with this directory on ``PYTHONPATH``) can import them by name.
"""

from __future__ import annotations

import os
import signal
import uuid
from pathlib import Path

import numpy as np


def _exists(payload: dict, key: str) -> bool:
    path = payload.get(key)
    return bool(path) and Path(path).exists()


def square(payload: dict) -> dict:
    """Return ``x**2``; misbehave as the payload asks.

    Payload keys: ``name`` and ``x`` (required); optional ``marker_dir`` (one
    file per call), ``fail`` / ``fail_if_exists`` (raise ValueError),
    ``crash`` (``os._exit`` the worker), ``interrupt_if_exists`` (raise
    KeyboardInterrupt), ``exit_if_exists`` (``os._exit`` the process), ``sigint_self``
    (send SIGINT to its own process, as a Ctrl-C reaches every process of the terminal's
    group; only in a pool worker).
    """
    if payload.get("marker_dir"):
        marker = Path(payload["marker_dir"]) / f"{payload['name']}.{uuid.uuid4().hex}"
        marker.write_text(str(os.getpid()))
    if payload.get("sigint_self"):
        os.kill(os.getpid(), signal.SIGINT)  # delivered before the next bytecode
    if _exists(payload, "interrupt_if_exists"):
        raise KeyboardInterrupt
    if _exists(payload, "exit_if_exists"):
        os._exit(3)
    if payload.get("crash"):
        os._exit(13)
    x = payload["x"]
    if payload.get("fail") or _exists(payload, "fail_if_exists"):
        raise ValueError(f"bad x={x}")
    return {"x": x, "y": x * x, "half": np.float64(x / 2), "seed": payload.get("seed", 0)}


def not_a_dict(payload: dict) -> list:
    """Return a list instead of a row."""
    return [payload["x"]]


def unserialisable(payload: dict) -> dict:
    """Return a row holding a value JSON cannot encode."""
    return {"x": payload["x"], "obj": object()}


def collide(payload: dict) -> dict:
    """Return a row with a key reserved by the engine."""
    return {"x": payload["x"], "status": "great", "id": "other"}
