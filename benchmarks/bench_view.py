"""Frames of 10,000 agents drawn in the browser: ``python benchmarks/bench_view.py``.

Writes a run folder of ``--agents`` agents (random walks, the project's own writer), serves it
with ``flocking view``'s server, plays it in headless Chromium (Debian's ``chromium``, through
Playwright) at a speed where every animation frame of the page has a new run frame to draw,
and reads back from the page how many run frames it drew per wall second while playing
(chunks fetched as it plays, as a user sees it) and what one draw cost (``performance.now()``
around each pane's draw). The issue's target: 30 frames per second at 10,000 agents.

Writes docs/results/view.md (command, date, commit, browser) and prints it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from provenance import commit as _commit

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "view.md"
TARGET_FPS = 30.0


def make_run(folder: Path, n: int, frames: int, dt_run: float, seed: int = 0) -> Path:
    """A complete 2-D flocking run folder of ``n`` agents (random walks, FMOA cases)."""
    from flocking.model.trajectory import Trajectory
    from flocking.runs.io import save_run
    from flocking.scenarios import load_scenario

    rng = np.random.default_rng(seed)
    t = np.arange(frames) * dt_run
    steps = rng.normal(0.0, 0.3, (frames, n, 2)).astype(np.float32)
    q = np.cumsum(steps, axis=0) + rng.uniform(0, 200, (1, n, 2)).astype(np.float32)
    p = np.zeros_like(q)
    labels = rng.integers(0, 6, (frames, n)).astype(np.int8)
    traj = Trajectory(
        t=t, q=q, p=p, path=np.zeros((frames, n), dtype=np.float32), labels=labels,
        target_q=None, target_p=None, stop_reason="duration", dt=dt_run,
        min_clearance_steps=np.full(n, 1.0), inside_steps=np.zeros(n, dtype=int), channels={},
    )  # fmt: skip
    save_run(folder, load_scenario("paper"), traj, {"seed": seed})
    return folder


def measure(run_dir: Path, speed: str, chromium: str) -> dict:
    """Play ``run_dir`` once in the browser; the page's counts."""
    from playwright.sync_api import sync_playwright

    from flocking.ui.cli import serve
    from flocking.ui.runs import open_runs

    server = serve("127.0.0.1", 0, None, "--host", "--port", "--token", runs=open_runs([run_dir]))
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 900}, bypass_csp=True)
            page.goto(server.url)
            page.wait_for_function("window.__flocking_state.ready", timeout=120_000)
            page.wait_for_function(  # the first frame drawn, then from the start
                "window.__flocking_state.panes[0].frame === 0"
                " && window.__flocking_state.draws.count > 0",
                timeout=120_000,
            )
            browser_version = browser.version
            page.select_option("#speed", speed)
            # count the animation frames and the run frames drawn while it plays
            result = page.evaluate(
                """() => new Promise((done) => {
                  const S = window.__flocking_state;
                  const d0 = { ...S.draws };
                  let ticks = 0, t0 = null;
                  document.getElementById("play").click();
                  function tick(now) {
                    if (t0 === null) t0 = now;
                    ticks += 1;
                    if (S.playing || ticks < 5) { requestAnimationFrame(tick); return; }
                    done({ wall_s: (now - t0) / 1000, ticks,
                           drawn: S.draws.count - d0.count, ms: S.draws.ms - d0.ms,
                           max_ms: S.draws.maxMs, frames: S.panes[0].frames,
                           drawn_agents: S.panes[0].drawn, ended: S.panes[0].ended });
                  }
                  requestAnimationFrame(tick);
                })"""
            )
            result["browser"] = browser_version
            browser.close()
    finally:
        server.stop()
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=10_000)
    ap.add_argument("--frames", type=int, default=480)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    chromium = (
        os.environ.get("FLOCKING_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    )
    commit = _commit()  # read before the runs: the code measured is the code at this commit
    dt_run = 0.25  # [s] run time per frame; at speed 16 a 60 Hz page has 1.07 new frames a tick
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = make_run(Path(tmp) / "run", args.agents, args.frames, dt_run)
        for _ in range(args.repeats):
            r = measure(run_dir, "16", chromium)
            rows.append(r)
            print(r, file=sys.stderr, flush=True)
    fps = [r["drawn"] / r["wall_s"] for r in rows]
    lines = [
        "# The page: frames of 10,000 agents drawn in the browser",
        "",
        f"Command: `python benchmarks/bench_view.py {' '.join(sys.argv[1:])}`".rstrip() + "  ",
        f"Date: {dt.date.today().isoformat()}, commit {commit}  ",
        f"Browser: headless Chromium {rows[0]['browser']} (Playwright), "
        f"{platform.machine()}, {os.cpu_count()} cores, load average "
        + " / ".join(f"{x:.1f}" for x in os.getloadavg())
        + " (1 / 5 / 15 min) at the end",
        "",
        f"A run of {args.agents:,} agents (2-D, coloured by FMOA case), {args.frames} frames "
        f"{dt_run:g} s apart, served by `flocking view` and played at speed 16 (more than one "
        "new run frame per animation frame): *drawn per s* counts the run frames the page drew "
        "per wall second while it played, fetching its chunks as it went; *draw* is the cost "
        "of one pane's draw (top view and dots). "
        f"The issue's target is {TARGET_FPS:g} frames per second.",
        "",
        "| play | agents drawn | animation frames per s | run frames drawn per s | "
        "draw mean [ms] | draw max [ms] | draws per s the draw allows | played to the end |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for k, (r, f) in enumerate(zip(rows, fps, strict=True)):
        lines.append(
            f"| {k + 1} | {r['drawn_agents']:,} | {r['ticks'] / r['wall_s']:.1f} | {f:.1f} | "
            f"{r['ms'] / max(r['drawn'], 1):.1f} | {r['max_ms']:.1f} | "
            f"{1000 * r['drawn'] / max(r['ms'], 1e-9):.0f} | {'yes' if r['ended'] else 'no'} |"
        )
    met = min(fps) >= TARGET_FPS
    lines += [
        "",
        f"Slowest play: {min(fps):.1f} frames per second: the {TARGET_FPS:g} fps target is "
        f"{'met' if met else 'NOT met'} on this machine. When the page's animation frames "
        "come slower than the draws allow, the browser's frame rate (a loaded machine, "
        "software rendering) is what limits it, not the drawing.",
        "",
    ]
    text = "\n".join(lines)
    OUT.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
