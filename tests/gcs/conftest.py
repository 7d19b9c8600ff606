"""Fixtures for the MAVLink tests: simulated fleets and plain stations, always stopped."""

from __future__ import annotations

import pytest


@pytest.fixture
def clock(request):
    """A lockstep mission clock for the test's simulated vehicles and station (one process):
    the test's own thread is one of its participants, so mission time stands still while the
    test's code runs and moves only while it waits in the clock. Its nominal time scale (for
    timeouts given in wall seconds) is the module's ``CLOCK_SCALE``, else mavtest's SCALE."""
    from mavtest import SCALE

    from flocking.base.clock import LockstepClock

    c = LockstepClock(time_scale=getattr(request.module, "CLOCK_SCALE", SCALE))
    with c.participant("test"):
        yield c


@pytest.fixture
def fleets(request):
    """Start simulated fleets through ``fleets(...)``; every one is stopped afterwards. In a
    test that uses the ``clock`` fixture they run on it."""
    from mavtest import SCALE

    from flocking.sitl.sim_vehicle import SimFleet

    started = []
    shared = request.getfixturevalue("clock") if "clock" in request.fixturenames else None

    def make(*args, **kwargs):
        kwargs.setdefault("time_scale", SCALE)
        if shared is not None:
            kwargs.setdefault("clock", shared)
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
