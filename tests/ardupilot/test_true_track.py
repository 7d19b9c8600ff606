"""TrueTrack's send times: a late read or a backlog read at once does not move a sample."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from arducopter_sitl import TrueTrack


def _track(speedup: float) -> TrueTrack:
    return TrueTrack(SimpleNamespace(speedup=speedup, instances=[SimpleNamespace(sysid=1)]))


def test_send_times_ignore_a_backlog_read_late():
    s, rng = 3.0, np.random.default_rng(0)
    boot = np.arange(0.0, 20.0, 0.02)  # SYSTEM_TIME at 50 Hz of the boot clock
    sent = 100.0 + boot / s
    delay = rng.exponential(0.003, boot.size)  # a reader that mostly keeps up...
    read = sent + delay
    stall = (sent > 103.0) & (sent < 103.25)  # ...then waits 0.25 s and reads a backlog
    read[stall] = sent[stall][-1] + 0.25
    track = _track(s)
    track.clock[1] = list(zip(read, boot, strict=True))
    est = track.sent_wall(1, boot)
    assert np.abs(read - sent)[stall].max() > 0.2  # what the read times were off by
    assert np.all(est >= sent - 1e-9)  # an upper bound...
    assert np.abs(est - sent).max() < 0.01  # ...within 10 ms, through the stall


def test_send_times_follow_a_boot_clock_slower_than_the_speedup():
    s = 3.0
    boot = np.arange(0.0, 10.0, 0.02)
    sent = 50.0 + boot / (0.8 * s)  # SITL held only 80% of its speed-up
    track = _track(s)
    track.clock[1] = list(zip(sent + 0.001, boot, strict=True))
    est = track.sent_wall(1, boot)
    # the next read is 0.02 s of boot clock on: at 80% its bound is off by 0.02 * 0.25 / s more
    assert np.all(est >= sent) and np.abs(est - sent).max() < 0.001 + 0.02 * 0.25 / s + 1e-9
