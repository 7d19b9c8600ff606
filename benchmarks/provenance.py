"""What a results page says about where its numbers came from: the commit and the load.

Imported by the scripts beside it (``python benchmarks/NAME.py`` puts this folder first on
``sys.path``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commit() -> str:
    """The checkout's short commit, with " (uncommitted changes)" when ``src/`` or
    ``benchmarks/`` differ from it; "unknown" outside a git checkout."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True, cwd=ROOT).stdout.strip()  # fmt: skip
        status = ["git", "status", "--porcelain", "src", "benchmarks"]
        dirty = subprocess.run(status, capture_output=True, text=True, check=True, cwd=ROOT)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" (uncommitted changes)" if dirty.stdout.strip() else "")


def load() -> str:
    """The load averages over 1, 5 and 15 minutes."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


@contextmanager
def busy_loops(k: int, nice: int = 0) -> Iterator[None]:
    """``k`` processes that keep cores busy (``python -c 'while True: pass'``) for the block:
    the load issue 17 names for its ten-run check; at CPU priority ``nice`` (negative: above
    everything else, as another tenant's load on the host is; needs root)."""

    def priority() -> None:
        if nice:
            os.nice(nice)

    loops = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], preexec_fn=priority)
        for _ in range(k)
    ]
    try:
        yield
    finally:
        for p in loops:
            p.kill()
            p.wait()
