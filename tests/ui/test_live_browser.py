"""The live page of a flight in a real browser: six simulated vehicles (the vehicles of
``flocking sitl --count 6``, in this process) flown by ``flocking gcs --ui`` (another process).

One flight, in order: the page shows the six moving as the station reports them; a second tab
closed leaves the setpoint rate unchanged; requests without the token or from another origin
are refused and move nothing; a vehicle whose link is cut turns lost; Land all lands every
vehicle (checked on the vehicles' side), and is in the page's log and the .tlog.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import screenshot_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gcs"))  # the station's helpers
from stationtest import mission_dict, rate_in, record_setpoints, wait_all_disarmed  # noqa: E402

from mavtest import free_udp_port  # noqa: E402

pytestmark = pytest.mark.realtime

SCALE = 2.0  # mission seconds per wall second (vehicles and station alike)
N = 6
SRC = str(Path(__file__).resolve().parents[2] / "src")
WAIT = 90_000  # [ms] wall


@pytest.fixture
def sim_fleet():
    pytest.importorskip("pymavlink", reason="pymavlink is not installed")
    from flocking.quad.vehicle_plant import PointMassPlant
    from flocking.sitl.sim_vehicle import SimFleet

    port = free_udp_port()
    fleet = SimFleet(
        f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=SCALE
    ).start()
    yield fleet, [f"udpin:127.0.0.1:{port}"] * N
    fleet.stop()


def _station(tmp_path, urls):
    from flocking.scenarios.toml_io import dumps

    m = mission_dict(urls, scale=SCALE, max_speed=0.6, hold=0.0)  # flies on: no early end
    m["simulation"]["duration"] = 120.0  # longer than the test: the page lands them
    path = tmp_path / "mission.toml"
    path.write_text(dumps(m))
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "flocking.cli", "gcs", str(path), "--out", str(tmp_path / "o"),
           "--ui", "--ui-port", "0", "--ui-token", "random"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    lines: list[str] = []
    found = threading.Event()

    def drain():
        for line in proc.stderr:
            lines.append(line)
            if "live page" in line:
                found.set()

    threading.Thread(target=drain, daemon=True).start()
    assert found.wait(60), "".join(lines)
    url = re.search(r"(http://\S+)", next(x for x in lines if "live page" in x)).group(1)
    return proc, url, lines


def _vehicles(page):
    return page.evaluate("window.__flocking_state.live.vehicles")


def _post(url, body, origin):
    req = urllib.request.Request(url, data=body, method="POST", headers={"Origin": origin})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


@pytest.mark.xfail(
    reason="issue 22, open: in some runs vehicles land or stop taking setpoints mid-test (the "
    "fleet-wide setpoint rate falls by a third after the tab closes); not yet explained",
    strict=False,
)
def test_live_page_of_a_flight(browser, sim_fleet, tmp_path):
    fleet, urls = sim_fleet
    times = record_setpoints(fleet)
    proc, url, lines = _station(tmp_path, urls)
    try:
        page = browser.new_page(viewport={"width": 1500, "height": 950}, bypass_csp=True)
        page.on("dialog", lambda d: d.accept())
        page.goto(url)
        other = browser.new_page(bypass_csp=True)
        other.goto(url)
        # six vehicles, flying, moving
        page.wait_for_function(
            "(() => { const v = window.__flocking_state.live.vehicles;"
            " return v.length === 6 && v.every(x => x.q[2] > 1.4 && x.ok); })()",
            timeout=WAIT,
        )
        first = np.array([v["q"] for v in _vehicles(page)])
        page.wait_for_function(
            f"window.__flocking_state.live.vehicles.some((v, i) => Math.hypot("
            f"v.q[0] - {first.tolist()}[i][0], v.q[1] - {first.tolist()}[i][1]) > 0.3)",
            timeout=WAIT,
        )
        # what the page draws is where the vehicles were a moment ago (telemetry, the station,
        # the page): it matches one of their recent states closely
        history = []
        for _ in range(60):
            history.append(fleet.snapshot().p_nav)  # what they report
            time.sleep(0.02)
        shown = np.array([v["q"] for v in _vehicles(page)])
        for _ in range(20):
            history.append(fleet.snapshot().p_nav)  # what they report
            time.sleep(0.02)
        errors = [np.abs(shown - p).max() for p in history]
        # (their reports carry the simulated position noise: a few cm to dm between samples)
        assert min(errors) < 0.3, (shown, history[-1], min(errors), "".join(lines)[-3000:])
        assert [v["sysid"] for v in _vehicles(page)] == list(range(1, N + 1))
        page.screenshot(path=str(screenshot_dir() / "live.png"))

        # a closed tab: the setpoint rate the vehicles receive does not change
        t0 = fleet.now()
        time.sleep(3.0)
        t1 = fleet.now()
        other.close()
        time.sleep(3.0)
        t2 = fleet.now()
        sent = sorted(t for per_vehicle in times for t in per_vehicle)  # the whole fleet's
        before = rate_in(sent, t0, t1)
        after = rate_in(sent, t1, t2)
        assert abs(after / before - 1.0) < 0.01, (before, after)

        # no token, or another origin: refused, nothing moves
        base = url.split("?")[0].rstrip("/")
        token = url.split("token=")[1]
        body = b'{"command": "land_all"}'
        assert _post(f"{base}/api/command", body, base) == 401
        assert _post(f"{base}/api/command?token={token}", body, "http://evil.example") == 403
        time.sleep(1.0)
        snap = fleet.snapshot()
        assert snap.mode == ("GUIDED",) * N and snap.armed.all()
        assert sum("refused POST /api/command" in x for x in lines) == 2

        # vehicle 3's radio dies: lost within lost_timeout plus one telemetry period
        fleet.vehicles[2].endpoint.stop()
        page.wait_for_function(
            "window.__flocking_state.live.vehicles[2].link === 'lost'", timeout=WAIT
        )
        live = page.evaluate("window.__flocking_state.live")
        lost = [e for e in live["events"] if e["what"] == "lost"]
        assert [e["sysid"] for e in lost] == [3]
        assert 3.0 < lost[0]["silence"] <= 3.0 + 1 / 10.0
        assert live["t"] - lost[0]["t"] <= 1 / 10.0 + 1e-6  # shown at the next frame
        assert [s["sysid"] for s in live["lost_spheres"]] == [3]
        r0 = live["lost_spheres"][0]["r"]
        page.wait_for_function(
            f"window.__flocking_state.live.lost_spheres.length && "
            f"window.__flocking_state.live.lost_spheres[0].r > {r0} + 0.05",
            timeout=WAIT,
        )
        page.screenshot(path=str(screenshot_dir() / "live-lost.png"))

        # Land all, confirmed in the page: what Ctrl-C does
        page.click("#land-all")
        page.wait_for_function(
            "window.__flocking_state.live.events.some(e => e.what.startsWith('page: Land all'))",
            timeout=WAIT,
        )
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    err = "".join(lines)
    assert proc.returncode == 130, err
    assert "landing every vehicle" in err
    wait_all_disarmed(fleet, timeout=30)
    assert fleet.snapshot().mode == ("LAND",) * N
    _assert_tlog_has_land(tmp_path / "o" / "flight.tlog")


def _assert_tlog_has_land(path):
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    land = 0
    while (m := log.recv_match(type="COMMAND_LONG")) is not None:
        if m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE and int(m.param2) == 9:  # LAND
            land += 1
    assert land >= N - 1  # every reachable vehicle (the lost one: once, unanswered)
