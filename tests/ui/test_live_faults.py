"""A fault in the page's own threads (the feed that hands it frames) is the station's: the
flight ends, every vehicle lands, one ThreadFault names the thread. In lockstep, no browser."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gcs"))  # the station's helpers
from stationtest import make_mission, wait_all_disarmed  # noqa: E402

from flocking.base.errors import ThreadFault  # noqa: E402
from flocking.gcs.station import fly_mission  # noqa: E402
from flocking.quad.vehicle_plant import PointMassPlant  # noqa: E402
from flocking.ui.live import FEED, LiveFeed  # noqa: E402
from mavtest import free_udp_port  # noqa: E402

matplotlib.use("Agg")

CLOCK_SCALE = 5.0
N = 3


class Injected(RuntimeError):
    """The fault the test injects."""


class FailingServer:
    """A page server whose publish fails once the vehicles fly."""

    def __init__(self, fleet):
        self.fleet, self.frames = fleet, 0

    def publish(self, text: str) -> None:
        if (self.fleet.snapshot().q[:, 2] > 1.0).all():
            raise Injected("the page's feed broke")
        self.frames += 1


def test_a_failed_page_feed_lands_every_vehicle(clock, fleets, tmp_path):
    ports = [free_udp_port() for _ in range(N)]
    fleet = fleets([f"udpout:127.0.0.1:{p}" for p in ports], count=N, plant=PointMassPlant())
    mission = make_mission([f"udpin:127.0.0.1:{p}" for p in ports])
    feed = LiveFeed()
    server = FailingServer(fleet)
    feed.attach_server(server)
    with pytest.raises(ThreadFault) as err:
        fly_mission(mission, tmp_path / "flight", clock=fleet.clock, observer=feed)
    assert err.value.thread == FEED and isinstance(err.value.error, Injected)
    assert "\n" not in str(err.value) and server.frames > 0
    wait_all_disarmed(fleet, timeout=20)
    snap = fleet.snapshot()
    assert not snap.armed.any() and (snap.q[:, 2] < 0.05).all()
    assert not (tmp_path / "flight" / "complete.json").exists()
