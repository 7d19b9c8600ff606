"""Helpers shared by the CLI tests: a tiny scenario and a subprocess runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

TINY = """
name = "tiny"
seed = 3
algorithm = "fmoa"

[agents]
count = 12
region = [[0.0, 0.0], [30.0, 30.0]]
min_separation = 3.0

[[obstacles.spheres]]
center = [60.0, 15.0]
radius = 5.0

[target]
position = [90.0, 15.0]

[simulation]
duration = 15.0
record_every = 50
"""


def write_tiny(folder: Path, extra: str = "", name: str = "tiny.toml") -> Path:
    path = folder / name
    path.write_text(TINY + extra)
    return path


def flocking(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the command line as a user would, in a fresh interpreter."""
    src = str(Path(__file__).resolve().parents[1] / "src")
    path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "PYTHONPATH": path}
    return subprocess.run(
        [sys.executable, "-m", "flocking.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )
