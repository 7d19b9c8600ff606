"""Fixtures for the MAVLink tests: simulated fleets and plain stations, always stopped."""

from __future__ import annotations

import pytest


@pytest.fixture
def fleets():
    """Start simulated fleets through ``fleets(...)``; every one is stopped afterwards."""
    from mavtest import SCALE

    from flocking.sitl.sim_vehicle import SimFleet

    started = []

    def make(*args, **kwargs):
        kwargs.setdefault("time_scale", SCALE)
        fleet = SimFleet(*args, **kwargs).start()
        started.append(fleet)
        return fleet

    yield make
    for f in started:
        f.stop()
    for f in started:
        assert f.error is None
        for v in f.vehicles:
            assert v.endpoint.error is None
            assert not v.endpoint.alive


@pytest.fixture
def station_factory():
    from mavtest import PlainStation

    made = []

    def make(urls, **kwargs):
        s = PlainStation(urls, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
