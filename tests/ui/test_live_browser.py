"""The live page of a flight in a real browser: six simulated vehicles (the vehicles of
``flocking sitl --count 6``) flown by the station with its page (``flocking gcs --ui``), all in
this process on one lockstep clock.

Mission time stands still while the test's own thread runs (it is one of the clock's
participants), so the browser, however slow, sees the flight frame by frame: the test moves
the mission on one telemetry period at a time and lets the page catch up; the page keeps every
frame it got (``?log=1``) and the checks are made on that log after the fact.

One flight, in order: the page shows the six moving as the station reports them; a second tab
closed leaves the setpoint rate unchanged; requests without the token or from another origin
are refused and move nothing; a vehicle whose link is cut turns lost within lost_timeout plus
one telemetry period; Land all lands every vehicle (checked on the vehicles' side), and is in
the page's log and the .tlog.
"""

from __future__ import annotations

import json
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import screenshot_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gcs"))  # the station's helpers
from stationtest import (  # noqa: E402
    Background,
    mission_dict,
    record_setpoints,
    wait_all_disarmed,
    wait_flying,
)

from mavtest import free_udp_port  # noqa: E402

pytestmark = pytest.mark.slow

CLOCK_SCALE = 5.0  # the mission's station.time_scale (its wall-second timeouts)
N = 6
TELEMETRY_HZ = 10.0
SETPOINT_HZ = 10.0
LOST_TIMEOUT = 3.0
WAIT = 60_000  # [ms] wall: the page catching up on a busy machine (no mission time passes)


@pytest.fixture
def clock():
    """A lockstep mission clock with the test's thread as a participant (tests/gcs's)."""
    from flocking.base.clock import LockstepClock

    c = LockstepClock(time_scale=CLOCK_SCALE)
    with c.participant("test"):
        yield c


@pytest.fixture
def sim_fleet(clock):
    """Six simulated vehicles on ``clock`` on one UDP port (``flocking sitl --count 6``);
    stopped afterwards."""
    pytest.importorskip("pymavlink", reason="pymavlink is not installed")
    from flocking.quad.vehicle_plant import PointMassPlant
    from flocking.sitl.sim_vehicle import SimFleet

    port = free_udp_port()
    fleet = SimFleet(
        f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=CLOCK_SCALE,
        clock=clock,
    ).start()  # fmt: skip
    yield fleet, [f"udpin:127.0.0.1:{port}"] * N
    fleet.stop()
    assert fleet.error is None


class Recorder:
    """The server as the feed sees it: every frame handed out is kept (parsed) and passed on."""

    def __init__(self, server):
        self.server = server
        self.frames: list[dict] = []

    def publish(self, message: str) -> None:
        self.frames.append(json.loads(message))
        self.server.publish(message)


def _wall_wait(predicate, timeout=WAIT / 1000):
    """Wait in wall time, mission time standing still (the test's thread is running)."""
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


T0 = time.monotonic()


def _log_time(what):
    print(f"[{time.monotonic() - T0:7.1f} s wall] {what}", file=sys.stderr)


def _rate(times, t0, t1) -> float:
    """Arrivals per mission second in [t0, t1)."""
    t = np.asarray(times)
    return np.count_nonzero((t >= t0) & (t < t1)) / (t1 - t0)


def _post(url, body, origin):
    req = urllib.request.Request(url, data=body, method="POST", headers={"Origin": origin})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


class Flight:
    """The station, its page and the simulated fleet on ``clock``; ``step()`` moves the
    mission to the feed's next frame and waits (wall time, mission time standing still) for
    the page to have it."""

    def __init__(self, clock, fleet, feed, recorder, page):
        self.clock, self.fleet, self.feed, self.rec, self.page = clock, fleet, feed, recorder, page

    def step(self) -> dict:
        k = len(self.rec.frames)
        c = self.clock
        assert c.wait_for(lambda: len(self.rec.frames) > k, c.now() + 1.0), "no frame"
        last = self.rec.frames[-1]["seq"]
        self.page.wait_for_function(
            f"(window.__flocking_log || []).some(f => f.seq === {last})", timeout=WAIT
        )
        return self.rec.frames[-1]

    def run(self, seconds: float) -> None:
        end = self.clock.now() + seconds
        while self.clock.now() < end:
            self.step()

    def log(self) -> list[dict]:
        return self.page.evaluate("window.__flocking_log")


def test_live_page_of_a_flight(browser, servers, clock, sim_fleet, tmp_path):
    from flocking.gcs.mission_file import mission_from_dict
    from flocking.gcs.station import fly_mission
    from flocking.ui.live import LiveFeed

    fleet, urls = sim_fleet
    times = record_setpoints(fleet)
    d = mission_dict(
        urls, scale=CLOCK_SCALE, max_speed=0.6, hold=0.0, telemetry_hz=TELEMETRY_HZ,
        setpoint_hz=SETPOINT_HZ, lost_timeout=LOST_TIMEOUT,
    )  # fmt: skip
    d["simulation"]["duration"] = 300.0  # flies on (hold 0): the page lands them long before
    mission = mission_from_dict(d, "live page test")
    feed = LiveFeed()
    server = servers(live=feed, token="random")
    rec = Recorder(server)
    feed.attach_server(rec)
    out = tmp_path / "flight"
    bg = Background(lambda: fly_mission(mission, out, clock=clock, observer=feed), clock)

    page = browser.new_page(viewport={"width": 1500, "height": 950}, bypass_csp=True)
    page.on("dialog", lambda d: d.accept())
    page.goto(server.url + "&log=1")
    page.wait_for_function("window.__flocking_state.ready", timeout=WAIT)
    flight = Flight(clock, fleet, feed, rec, page)

    _log_time("six vehicles")
    # ---- six vehicles, flying, moving as the station reports them
    wait_flying(fleet)
    assert clock.wait_for(lambda: feed.phase == "formation", clock.now() + 10.0)
    _log_time("formation")
    flight.run(6.0)
    _log_time("6 s run")
    log = flight.log()
    by_seq = {f["seq"]: f for f in rec.frames}
    assert all(f == by_seq[f["seq"]] for f in log)  # what it got is what was handed out
    shown = [f for f in log if f["phase"] == "formation"]
    assert len(shown) >= 6.0 * TELEMETRY_HZ - 1
    assert all([v["sysid"] for v in f["vehicles"]] == list(range(1, N + 1)) for f in shown)
    q = np.array([[v["q"] for v in f["vehicles"]] for f in shown])  # (frames, n, 3)
    assert (q[:, :, 2] > 1.4).all()
    assert np.linalg.norm(q[-1, :, :2] - q[0, :, :2], axis=1).max() > 0.3  # moving
    # each position drawn is one the station itself observed (its flight record) within a
    # telemetry period: the page shows the station's view, not something else
    station = feed.fleet.frames.arrays()
    # the feed and the station look at the same instants in lockstep, in either order: the
    # frames of the last telemetry period may not be in the station's record yet
    done = station["t"][-1] - 1.0 / TELEMETRY_HZ
    judged = [(f, qf) for f, qf in zip(shown, q, strict=True) if f["t"] <= done]
    assert len(judged) >= len(shown) - 2
    for f, qf in judged:
        near = np.abs(station["t"] - f["t"]) <= 1.0 / TELEMETRY_HZ + 1e-9
        for i in range(N):
            assert np.any(np.all(station["q"][near, i] == qf[i], axis=1)), (f["t"], i)
    page.screenshot(path=str(screenshot_dir() / "live.png"))

    # ---- a closed tab: the setpoint rate the vehicles receive (mission time) does not change
    other = browser.new_page(bypass_csp=True)
    other.goto(server.url)
    other.wait_for_function("window.__flocking_state.ready", timeout=WAIT)
    _wall_wait(lambda: server.clients == 2)
    flight.step()
    other.wait_for_function("window.__flocking_state.live.frames > 0", timeout=WAIT)
    _log_time("second tab")
    t0 = clock.now()
    flight.run(5.0)
    t1 = clock.now()
    other.close()
    _wall_wait(lambda: server.clients == 1)
    flight.run(5.0)
    t2 = clock.now()
    sent = sorted(t for per_vehicle in times for t in per_vehicle)  # the whole fleet's
    before, after = _rate(sent, t0, t1), _rate(sent, t1, t2)
    assert abs(after / before - 1.0) < 0.01, (before, after)
    assert abs(before / (N * SETPOINT_HZ) - 1.0) < 0.01, before  # every vehicle, every period

    _log_time("no token")
    # ---- no token, or another origin: refused, nothing moves
    base = server.url.split("?")[0].rstrip("/")
    body = b'{"command": "land_all"}'
    assert _post(f"{base}/api/command", body, base) == 401
    assert _post(f"{base}/api/command?token={server.token}", body, "http://evil.example") == 403
    assert len(server.refusals) == 2
    flight.run(1.0)
    snap = fleet.snapshot()
    assert snap.mode == ("GUIDED",) * N and snap.armed.all()
    assert not any(e.what.startswith("page:") for e in feed.fleet.events)
    assert feed.phase == "formation"

    _log_time("vehicle 3's")
    # ---- vehicle 3's radio dies: shown lost within lost_timeout plus one telemetry period
    t_cut = feed.fleet.clock()
    fleet.vehicles[2].endpoint.stop()
    flight.run(LOST_TIMEOUT + 1.0)
    log = flight.log()
    after_cut = [f for f in log if f["t"] >= t_cut]
    assert [f["seq"] for f in after_cut] == list(range(after_cut[0]["seq"], log[-1]["seq"] + 1))
    lost_frames = [f for f in after_cut if f["vehicles"][2]["link"] == "lost"]
    first = lost_frames[0]
    assert first["t"] - t_cut <= LOST_TIMEOUT + 1.0 / TELEMETRY_HZ + 1e-9, first["t"] - t_cut
    assert first["vehicles"][2]["silence"] > LOST_TIMEOUT
    assert all(f["vehicles"][2]["link"] == "lost" for f in after_cut if f["seq"] > first["seq"])
    assert all(v["link"] == "ok" for f in after_cut for k, v in enumerate(f["vehicles"]) if k != 2)
    last = log[-1]
    assert [s["sysid"] for s in last["lost_spheres"]] == [3]
    # its sphere bounds where it can be (the mission's bound; full size already: the silence
    # exceeds the lost coast, GUID_TIMEOUT): the vehicle's true position is inside
    sphere = last["lost_spheres"][0]
    truth = fleet.snapshot().q[2]
    assert np.linalg.norm(truth - np.array(sphere["c"])) < sphere["r"], (truth, sphere)
    lost_events = [e for e in last["events"] if e["what"] == "lost"]
    assert [e["sysid"] for e in lost_events] == [3]
    page.screenshot(path=str(screenshot_dir() / "live-lost.png"))

    _log_time("Land all")
    # ---- Land all, confirmed in the page: what Ctrl-C does
    page.click("#land-all")
    page.wait_for_function("window.__flocking_state.lastCommand", timeout=WAIT)
    assert page.evaluate("window.__flocking_state.lastCommand.ok")
    with pytest.raises(KeyboardInterrupt):
        bg.result(timeout=120)
    wait_all_disarmed(fleet, timeout=30)  # the lost one by its own GCS failsafe
    snap = fleet.snapshot()
    assert snap.mode == ("LAND",) * N and not snap.armed.any()
    end = rec.frames[-1]["seq"]  # the feed's last frame (the station has stopped)
    page.wait_for_function(f"window.__flocking_log.some(f => f.seq === {end})", timeout=WAIT)
    assert "page: Land all" in page.locator("#log").inner_text()
    log = flight.log()
    said = [e for e in log[-1]["events"] if e["what"].startswith("page: Land all")]
    assert len(said) == 1 and log[-1]["phase"] == "landed"
    assert rec.frames[-1]["phase"] == "landed"
    _assert_tlog_has_land(out / "flight.tlog")
    page.close()


def _assert_tlog_has_land(path):
    """Every reachable vehicle was sent LAND (DO_SET_MODE 9) in the .tlog."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    targets = set()
    while (m := log.recv_match(type="COMMAND_LONG")) is not None:
        if m.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE and int(m.param2) == 9:  # LAND
            targets.add(m.target_system)
    assert targets == set(range(1, N + 1))  # the lost one too: once, unanswered
