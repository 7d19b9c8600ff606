"""Fixtures of the page's tests: run folders made in place, a headless Chromium, servers that
are always stopped, and a folder for the screenshots (outside the repository)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = os.environ.get("FLOCKING_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"


def screenshot_dir() -> Path:
    """``$FLOCKING_SCREENSHOTS`` or ``$TMPDIR/flocking-ui-screenshots``: artefacts of the run."""
    d = Path(
        os.environ.get("FLOCKING_SCREENSHOTS")
        or Path(tempfile.gettempdir()) / "flocking-ui-screenshots"
    )
    d.mkdir(parents=True, exist_ok=True)
    return d


def make_run(
    folder: Path,
    n: int = 12,
    frames: int = 70,
    dim: int = 2,
    case: bool = True,
    kind: str | None = None,
    seed: int = 0,
) -> Path:
    """A complete flocking run folder of ``n`` agents over ``frames`` frames (random walks):
    the built-in scenario ``paper`` with a made-up trajectory, written by the project's own
    writer."""
    from flocking.model.trajectory import Trajectory
    from flocking.runs.io import save_run
    from flocking.scenarios import load_scenario

    rng = np.random.default_rng(seed)
    t = np.arange(frames) * 0.5
    q = np.cumsum(rng.normal(0.0, 1.0, (frames, n, dim)), axis=0) + rng.uniform(0, 60, (1, n, dim))
    p = np.gradient(q, axis=0)
    labels = rng.integers(0, 6, (frames, n)).astype(np.int8) if case else None
    traj = Trajectory(
        t=t, q=q, p=p, path=np.zeros((frames, n)), labels=labels, target_q=None, target_p=None,
        stop_reason="duration", dt=0.5, min_clearance_steps=np.full(n, 1.0),
        inside_steps=np.zeros(n, dtype=int), channels={},
    )  # fmt: skip
    metrics = {"seed": seed, "min_separation": 1.25, "nested": {"value": 2.5}}
    save_run(folder, load_scenario("paper"), traj, metrics)
    return folder


@pytest.fixture
def browser():
    """A headless Chromium through Playwright (skipped, saying why, when there is none)."""
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="playwright is not installed (pip install 'flocking[ui]')"
    )
    if not Path(CHROMIUM).exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium): browser tests skipped")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def servers():
    """``serve(**kw)``: a started UiServer on a free loopback port; all stopped afterwards."""
    pytest.importorskip("aiohttp", reason="aiohttp is not installed (pip install 'flocking[ui]')")
    from flocking.ui.cli import serve

    made = []

    def make(runs=None, live=None, token=None, host="127.0.0.1"):
        s = serve(host, 0, token, "--host", "--port", "--token", runs=runs, live=live)
        made.append(s)
        return s

    yield make
    for s in made:
        s.stop()
