"""The run viewer in a real browser: it plays recorded runs to their last frame, and what it
draws is what ``trajectory.npz`` holds."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import make_run, screenshot_dir

pytestmark = pytest.mark.realtime

WAIT = 60_000  # [ms] wall: the page's first load on a busy machine


def _open(browser, url):
    # the page forbids eval (its CSP); the test hooks evaluate strings, so the test bypasses it
    page = browser.new_page(viewport={"width": 1500, "height": 900}, bypass_csp=True)
    page.goto(url)
    page.wait_for_function("window.__flocking_state && window.__flocking_state.ready", timeout=WAIT)
    return page


def test_plays_two_runs_to_the_last_frame_and_draws_the_recorded_positions(
    browser, servers, tmp_path
):
    from flocking.ui.runs import open_runs

    a = make_run(tmp_path / "a", n=12, frames=70, seed=1)
    b = make_run(tmp_path / "b", n=9, frames=45, seed=2)
    server = servers(runs=open_runs([str(a), str(b)]))
    page = _open(browser, server.url)
    assert page.locator("section.pane").count() == 2
    page.select_option("#speed", "64")
    page.click("#play")
    page.wait_for_function(
        "window.__flocking_state.panes.every(p => p.ended) && !window.__flocking_state.playing",
        timeout=WAIT,
    )
    for k, folder in enumerate((a, b)):
        with np.load(folder / "trajectory.npz") as z:
            q_last, case_last = z["q"][-1], z["case"][-1]
        drawn = np.array(page.evaluate(f"window.__flocking_positions({k})")).reshape(q_last.shape)
        np.testing.assert_allclose(drawn, q_last.astype(np.float32), rtol=0, atol=0)
        assert page.evaluate(f"window.__flocking_cases({k})") == case_last.tolist()
    page.screenshot(path=str(screenshot_dir() / "view-two-runs.png"))
    _assert_dots_drawn_in_their_case_colours(page, 0, case_last_of(a))
    # scrubbing back to the start draws the first frame
    to_start = "s => { s.value = s.min; s.dispatchEvent(new Event('input')); }"
    page.eval_on_selector("#scrub", to_start)
    page.wait_for_function("window.__flocking_state.panes.every(p => p.frame === 0)", timeout=WAIT)
    with np.load(a / "trajectory.npz") as z:
        q0 = z["q"][0]
    drawn = np.array(page.evaluate("window.__flocking_positions(0)")).reshape(q0.shape)
    np.testing.assert_allclose(drawn, q0.astype(np.float32), rtol=0, atol=0)
    page.close()


def case_last_of(folder):
    with np.load(folder / "trajectory.npz") as z:
        return z["case"][-1]


def _assert_dots_drawn_in_their_case_colours(page, k, cases):
    """Every agent whose dot no other dot covers shows its FMOA case's colour on the canvas."""
    colours = page.evaluate("import('/static/draw.js').then(m => m.CASE_COLOURS)")
    pixels = [page.evaluate(f"window.__flocking_pixel({k}, {i})") for i in range(len(cases))]
    xy = np.array([p[:2] for p in pixels], dtype=float)
    far = np.ones(len(cases), dtype=bool)
    for i in range(len(cases)):
        d = np.abs(xy - xy[i]).max(axis=1)
        d[i] = np.inf
        far[i] = d.min() > 8  # no other dot (at most 8 px wide) reaches this one's centre
    assert far.sum() >= len(cases) // 2
    for i in np.flatnonzero(far):
        hexc = colours[int(cases[i]) % len(colours)]
        rgb = [int(hexc[j : j + 2], 16) for j in (1, 3, 5)]
        assert pixels[i][2:] == [*rgb, 255], (i, pixels[i], hexc)


def test_a_large_run_draws_a_sample_and_says_so(browser, servers, tmp_path):
    from flocking.ui.runs import MAX_DRAWN, open_runs

    big = make_run(tmp_path / "big", n=MAX_DRAWN + 5000, frames=3, case=True)
    server = servers(runs=open_runs([str(big)]))
    page = _open(browser, server.url)
    state = page.evaluate("window.__flocking_state.panes[0]")
    assert state["sampled"] and state["drawn"] == MAX_DRAWN and state["n"] == MAX_DRAWN + 5000
    note = page.locator(".note").inner_text()
    assert "sample" in note and f"{MAX_DRAWN:,}" in note
    page.close()
