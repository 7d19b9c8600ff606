"""Shared fixtures: the kernel backends a law can run on; for the MAVLink tests (tests/mavlink,
tests/gcs, tests/sitl) the lockstep clock, simulated fleets and plain stations, always stopped."""

from __future__ import annotations

import contextlib
import signal

import pytest
from hypothesis import settings

from flocking.core.compiled import numba_available

# Ctrl-C as in a terminal: `make test` started in the background by a shell without job control
# gets SIGINT ignored, and so (through exec) would every process the tests start: the interrupt
# tests would then test nothing, or wait for an interrupt that never comes. A handler here is
# reset to the default in every child at exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    with contextlib.suppress(ValueError):  # not the main thread: leave it
        signal.signal(signal.SIGINT, signal.default_int_handler)

# no wall-clock deadline on any property test: speed is measured in benchmarks/, never asserted
# in a test (hypothesis' default of 200 ms per example failed a fresh clone at load 8-18)
settings.register_profile("flocking", deadline=None)
settings.load_profile("flocking")

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))]  # fmt: skip


@pytest.fixture(scope="module", params=BACKENDS)
def each_backend(request):
    """The backend a test builds its laws with (``backend=each_backend``), once per backend;
    nothing reads it from the environment."""
    return request.param


@pytest.fixture
def clock(request):
    """A lockstep mission clock for the test's simulated vehicles and station (one process):
    the test's own thread is one of its participants, so mission time stands still while the
    test's code runs and moves only while it waits in the clock. Its nominal time scale (for
    timeouts given in wall seconds) is the module's ``CLOCK_SCALE``, else mavtest's SCALE."""
    from flocking.base.clock import LockstepClock
    from mavtest import SCALE

    c = LockstepClock(time_scale=getattr(request.module, "CLOCK_SCALE", SCALE))
    with c.participant("test"):
        yield c


@pytest.fixture
def fleets(request):
    """Start simulated fleets through ``fleets(...)``; every one is stopped afterwards. They
    run on the test's lockstep ``clock`` (a wall clock at ``SCALE`` in a ``realtime`` test)."""
    from flocking.sitl.sim_vehicle import SimFleet
    from mavtest import SCALE

    started = []
    shared = _mission_clock(request)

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


def _mission_clock(request):
    """The test's lockstep clock, or None (the wall clock) in a test marked ``realtime``."""
    if request.node.get_closest_marker("realtime") is not None:
        return None
    return request.getfixturevalue("clock")


@pytest.fixture
def station_factory(request):
    """Plain pymavlink stations (mavtest.PlainStation) on the test's clock, as ``fleets``."""
    from mavtest import PlainStation

    made = []
    shared = _mission_clock(request)

    def make(urls, **kwargs):
        if shared is not None:
            kwargs.setdefault("clock", shared)
        s = PlainStation(urls, **kwargs)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()
