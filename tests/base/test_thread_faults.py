"""Faults of a run's threads: recorded where the thread runs, the first one reported."""

from __future__ import annotations

import threading

import pytest

from flocking.base.errors import ThreadFault
from flocking.base.faults import Faults


def test_a_guarded_thread_records_its_exception_and_the_first_is_raised():
    told, seen = [], []
    faults = Faults(notify=lambda: told.append(1), now=lambda: 4.0)
    faults.on_first(seen.append)

    def boom():
        raise ValueError("bad\nvalue")

    for name in ("first", "second"):
        t = threading.Thread(target=faults.guard(boom, name))
        t.start()
        t.join()
    assert [f.thread for f in faults.all] == ["first", "second"] and len(told) == 2
    assert seen == [faults.first]  # the listener hears the first only
    with pytest.raises(ThreadFault) as err:
        faults.check()
    assert err.value is faults.first and err.value.t == 4.0
    assert str(err.value) == "first thread failed at t = 4.00 s: ValueError: bad value"
    assert err.value.record() == {
        "thread": "first", "error": "ValueError: bad value", "t": 4.0, "outcome": ""
    }  # fmt: skip


def test_nothing_recorded_nothing_raised():
    faults = Faults()
    faults.guard(lambda: None, "quiet")()
    faults.check()
    assert faults.first is None and faults.all == []
