"""Fixtures that start real ArduCopter SITL instances (tests/ardupilot/arducopter_sitl.py).

Every test module here marks its tests ``ardupilot`` and ``realtime`` (ArduPilot runs on its
own wall clock, ``--speedup`` times faster: it cannot share the cores with other tests and
keep its rate); tests marked ``ardupilot`` are skipped, with the reason, when no binary is
found.
"""

from __future__ import annotations

import pytest
from arducopter_sitl import ArduCopterFleet, skip_reason

#: the session's shared fleets, as their fixtures start them (stopped early by ``alone``)
SHARED: list[ArduCopterFleet] = []


def pytest_collection_modifyitems(config, items):
    # the tests that fly alone (the ``alone`` fixture) go last, in their own order: the
    # shared fleets are stopped for them and never started again
    items.sort(key=lambda item: "alone" in getattr(item, "fixturenames", ()))
    reason = skip_reason()
    if reason is None:
        return
    for item in items:
        if item.get_closest_marker("ardupilot") is not None:
            item.add_marker(pytest.mark.skip(reason=reason))


@pytest.fixture
def arducopters():
    """A factory: ``arducopters(n, **options)`` starts ``n`` instances (ArduCopterFleet's
    options) and waits for each one's heartbeat; all are stopped (SIGTERM) and their folders
    removed at the end of the test."""
    started: list[ArduCopterFleet] = []

    def start(n: int, ready: bool = True, **options) -> ArduCopterFleet:
        fleet = ArduCopterFleet(n, **options)
        started.append(fleet)
        fleet.start()
        if ready:
            fleet.wait_ready()
        return fleet

    yield start
    for fleet in started:
        fleet.stop()


@pytest.fixture
def alone():
    """Stops the session's shared fleets before the test: an idle ArduCopter at ``--speedup
    3`` takes about 7 % of a core (three measured here), the nine shared ones more than half
    of one of this machine's two. For a test whose vehicles must not fall behind: indoors,
    ArduCopter's visual odometry is unhealthy 300 ms (its clock) after its last fix and
    refuses to arm ("Arm: VisOdom: not healthy", seen with the shared fleets idling at a load
    average of 13). Such tests are run last (:func:`pytest_collection_modifyitems`)."""
    for fleet in SHARED:
        fleet.stop()


@pytest.fixture(scope="session")
def outdoor_six():
    """Six ArduCopter instances outdoors (GPS), ready to arm, shared by the tests that fly the
    built-in mission on them (each leaves them landed, disarmed and unsigned)."""
    fleet = ArduCopterFleet(6)
    SHARED.append(fleet)
    try:
        fleet.start()
        fleet.wait_ready()
        yield fleet
    finally:
        fleet.stop()


@pytest.fixture(scope="session")
def three_arducopters():
    """Three ArduCopter instances outdoors, ready to arm, for the session's tests in turn
    (faults, signing, the behavioural suite's last instance): each test leaves them landed,
    disarmed, unsigned, with the parameters it changed set back."""
    fleet = ArduCopterFleet(3)
    SHARED.append(fleet)
    try:
        fleet.start()
        fleet.wait_ready()
        yield fleet
    finally:
        fleet.stop()
