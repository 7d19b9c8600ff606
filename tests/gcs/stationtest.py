"""Helpers for the ground-station tests: missions on free ports, a station run in a thread,
and setpoint arrival times recorded on the simulated vehicles."""

from __future__ import annotations

import threading

import numpy as np

ORIGIN = (47.3977, 8.5456, 488.0)  # [deg, deg, m]
STATION_SCALE = 5.0  # simulated seconds per wall second in the station tests


def mission_dict(urls, scale=STATION_SCALE, max_speed=1.5, **station) -> dict:
    """A six-vehicle (or len(urls)) paper-formation mission; ``urls`` one per vehicle."""
    st = {
        "time_scale": scale,
        "setpoint_hz": 10.0,
        "telemetry_hz": 10.0,
        "link_rate": 1e6,
        "lost_timeout": 3.0,
        "on_loss": "hold",
        "loss_hold": 2.0,
        "takeoff_altitude": 1.5,
        "hold": 1.0,
        "status_every": 0.0,
        "discover_timeout": 10.0,
        "set_params": {"FS_GCS_ENABLE": 5},
        "origin": list(ORIGIN),  # indoors: the simulated vehicles have no EKF origin of their own
    }
    st.update(station)
    return {
        "name": "test-mission",
        "formation": {"table": "paper", "centre": [3.0, 3.0, 0.0], "heading_deg": 90.0},
        "guidance": {"law": "fmoa", "rate": 20.0, "max_speed": max_speed},
        "simulation": {"duration": 30.0, "tolerance": 0.1},
        "vehicle": [{"sysid": i + 1, "url": u} for i, u in enumerate(urls)],
        "station": st,
    }


def make_mission(urls, tmp_path=None, **station):
    from flocking.gcs.mission_file import mission_from_dict

    return mission_from_dict(mission_dict(urls, **station), "test mission", tmp_path)


class Background:
    """``fn()`` in a thread (a participant of ``clock`` when given); ``result()`` joins it and
    re-raises its exception. ``timeout`` [s] is wall time, or ``clock.from_wall`` of it."""

    def __init__(self, fn, clock=None):
        self._value = None
        self._error: BaseException | None = None
        self._clock = clock

        def run():
            try:
                self._value = fn()
            except BaseException as exc:  # handed to the test thread
                self._error = exc

        if clock is None:
            self._thread = threading.Thread(target=run, name="station under test", daemon=True)
            self._thread.start()
        else:
            self._thread = clock.start_thread(run, "station under test")

    def result(self, timeout: float = 60.0):
        if self._clock is None:
            self._thread.join(timeout)
            done = not self._thread.is_alive()
        else:
            c = self._clock
            done = c.join(self._thread, c.now() + c.from_wall(timeout))
        assert done, "the station did not finish"
        if self._error is not None:
            raise self._error
        return self._value


def record_setpoints(fleet) -> list[list[float]]:
    """Simulated times at which each vehicle accepted a setpoint (wraps its handler)."""
    times: list[list[float]] = []
    for ap in fleet.autopilots:
        got: list[float] = []
        times.append(got)
        orig = ap._on_set_position_target_local_ned

        def wrapped(msg, now, orig=orig, ap=ap, got=got):
            before = ap.setpoints_accepted
            out = orig(msg, now)
            if ap.setpoints_accepted > before:
                got.append(now)
            return out

        ap._on_set_position_target_local_ned = wrapped
    return times


def wait_on(fleet, predicate, timeout: float) -> bool:
    """Wait on the fleet's clock until ``predicate()`` (``timeout`` [s] wall, or its
    ``from_wall`` in mission time)."""
    c = fleet.clock
    return c.wait_for(predicate, c.now() + c.from_wall(timeout))


def wait_flying(fleet, altitude=1.45, timeout=30.0) -> None:
    """Until every simulated vehicle is in GUIDED above ``altitude``."""

    def flying():
        snap = fleet.snapshot()
        return all(m == "GUIDED" for m in snap.mode) and (snap.q[:, 2] > altitude).all()

    if not wait_on(fleet, flying, timeout):
        snap = fleet.snapshot()
        raise AssertionError(f"vehicles not flying: {snap.mode} {snap.q[:, 2]}")


def wait_transit(fleet, moved=0.3, timeout=30.0) -> None:
    """Until some vehicle has moved ``moved`` [m] horizontally from where it took off."""
    start = fleet.snapshot().q[:, :2]

    def moving():
        return np.linalg.norm(fleet.snapshot().q[:, :2] - start, axis=1).max() >= moved

    assert wait_on(fleet, moving, timeout), "the transit did not start"


def wait_all_disarmed(fleet, timeout=30.0) -> None:
    assert wait_on(fleet, lambda: not fleet.snapshot().armed.any(), timeout), "vehicles still armed"


def rate_in(times, t0, t1) -> float:
    """Arrivals per second between t0 and t1 (first to last arrival in the window)."""
    t = np.asarray(times)
    t = t[(t >= t0) & (t <= t1)]
    return (len(t) - 1) / (t[-1] - t[0])
