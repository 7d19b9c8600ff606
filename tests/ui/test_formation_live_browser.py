"""The live page of a simulated formation (``flocking formation ... --ui``) in a real browser:
every frame the page got is the simulation's own state at that time (its flight record), a
lost vehicle shows lost with its sphere, the page offers no commands and the server refuses
one; the run is the same with and without the page."""

from __future__ import annotations

import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from conftest import screenshot_dir

pytestmark = pytest.mark.slow

WAIT = 60_000  # [ms] wall: the page loading on a busy machine
OVERRIDES = ["simulation.duration=12", "faults.lose=[{vehicle = 2, at = 6.0}]"]


def _scenario():
    from flocking.formation.builtin_scenarios import load_formation

    return load_formation("formation-obstacle", OVERRIDES)


def test_the_page_shows_the_simulated_formation(browser, servers):
    from flocking.formation.run import run_formation
    from flocking.ui.sim_live import SimFeed

    feed = SimFeed(speed=None)  # as fast as it runs: the page gets what it gets
    server = servers(live=feed)
    feed.attach_server(server)
    page = browser.new_page(viewport={"width": 1500, "height": 950}, bypass_csp=True)
    page.goto(server.url + "?log=1")
    page.wait_for_function("window.__flocking_state.ready", timeout=WAIT)
    end = time.monotonic() + WAIT / 1000
    while server.clients < 1:  # the page's WebSocket is open before the first frame
        assert time.monotonic() < end
        time.sleep(0.01)
    out = {}
    worker = threading.Thread(target=lambda: out.update(r=run_formation(_scenario(), feed)))
    worker.start()
    worker.join(600)
    assert "r" in out, "the simulation did not finish"
    result = out["r"]
    last = feed.frames - 1
    page.wait_for_function(f"window.__flocking_log.some(f => f.seq === {last})", timeout=WAIT)
    log = page.evaluate("window.__flocking_log")
    assert log[-1]["seq"] == last and log[-1]["phase"] == "ended"  # (it holds)
    # each frame is the simulation's state at its time (the run's own record)
    traj = result.trajectory
    checked = 0
    for f in log:
        k = np.flatnonzero(traj.t == f["t"])
        if not len(k):
            continue  # before the mission's start (takeoff): not in the trajectory
        q = np.array([v["q"] for v in f["vehicles"]])
        np.testing.assert_array_equal(q, traj.q[k[0]])
        checked += 1
    assert checked >= 1
    # vehicle 3 (index 2) is lost at 6 s of the mission: shown lost, with its sphere
    lost = [f for f in log if f["vehicles"][2]["link"] == "lost"]
    assert lost and all(f["t"] >= 6.0 for f in lost)
    assert [s["sysid"] for s in log[-1]["lost_spheres"]] == [3]
    assert [e["sysid"] for e in log[-1]["events"] if e["what"] == "lost"] == [3]
    # a simulation takes no commands: none offered, and a request is refused
    assert not page.locator("#land-all").is_visible() and not page.locator("#hold").is_visible()
    base = server.url.rstrip("/")
    req = urllib.request.Request(
        f"{base}/api/command", data=b'{"command": "land_all"}', method="POST",
        headers={"Origin": base},
    )  # fmt: skip
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(req, timeout=30)
    assert err.value.code == 400
    page.screenshot(path=str(screenshot_dir() / "live-formation.png"))
    page.close()
    # the page only watched: the same flight without it
    again = run_formation(_scenario())
    np.testing.assert_array_equal(again.trajectory.q, traj.q)
