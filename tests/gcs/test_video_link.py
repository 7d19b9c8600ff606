"""The station's video receivers and its stall policy, without a flight: datagrams that are
not frames, frames of another vehicle or another camera, frames without telemetry, the
telemetry matched by time_boot_ms, and the hold of a vehicle whose video stalled."""

from __future__ import annotations

import socket
from types import SimpleNamespace

import numpy as np
import pytest

from flocking.base.errors import UsageError
from flocking.gcs.video_fleet import VideoFleet, hold_rows
from flocking.gcs.video_link import MATCH_WAIT, TelemetryHistory, VideoReceiver, attitude_between
from flocking.mavlink import video
from flocking.mavlink.frames import RoomFrame
from flocking.perception.camera import CameraSpec
from flocking.perception.scene import Scene
from flocking.quad.setpoint import Setpoint

pytest.importorskip("cv2")


class FakeHandle:
    """What a receiver reads of a VehicleHandle: ``latest`` ATTITUDE and LOCAL_POSITION_NED."""

    def __init__(self):
        self.latest = {}

    def send_state(self, tms, ned=(0.0, 0.0, -2.0), v_ned=(0.0, 1.0, 0.0), yaw=np.pi / 2,
                   euler=None, rates=None):  # fmt: skip
        roll, pitch, yaw = (0.0, 0.0, yaw) if euler is None else euler
        att = {"time_boot_ms": tms, "roll": roll, "pitch": pitch, "yaw": yaw}
        if rates is not None:  # ATTITUDE's body rates, FRD
            att.update(zip(("rollspeed", "pitchspeed", "yawspeed"), rates, strict=True))
        self.latest["ATTITUDE"] = SimpleNamespace(**att)
        self.latest["LOCAL_POSITION_NED"] = SimpleNamespace(
            time_boot_ms=tms, x=ned[0], y=ned[1], z=ned[2], vx=v_ned[0], vy=v_ned[1], vz=v_ned[2]
        )


def _receiver(clock, sysid=1, delay=0.0):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return VideoReceiver(sysid, ("127.0.0.1", port), CameraSpec(), Scene.room(), clock,
                         delay=delay).start()  # fmt: skip


def _send(rx, grams):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for g in grams:
            s.sendto(g, rx.address)


def _frame(sysid, fid, tms, w=160, h=120, fov=90.0):
    img = np.random.default_rng(fid).integers(0, 256, size=(h, w), dtype=np.uint8)
    return video.encode_frame(img, sysid, fid, tms, fov)


def _settle(clock, rx, predicate, wait=1.0):
    assert clock.wait_for(predicate, clock.now() + wait), rx.assembler.counts


def test_bad_datagrams_and_other_vehicles_frames_are_dropped_not_raised(clock):
    rx = _receiver(clock, sysid=2)
    h = FakeHandle()
    rx.attach(h, RoomFrame())
    try:
        garbage = [b"", b"FV", b"x" * 5000, b"\x00" * 28, bytes(range(256)) * 4]
        flipped = bytearray(_frame(2, 0, 0)[3])
        flipped[-1] ^= 0xFF
        _send(rx, garbage + [bytes(flipped)])
        _send(rx, _frame(7, 1, 100))  # another vehicle's frame on this port
        _send(rx, _frame(2, 2, 200, w=320, h=240))  # another camera's size
        _send(rx, _frame(2, 3, 300, fov=60.0))  # another field of view
        n = len(garbage) + 1 + 14 + 55 + 14
        _settle(clock, rx, lambda: rx.assembler.counts.datagrams == n)
        c = rx.assembler.counts
        assert c.corrupt == len(garbage) + 1
        assert c.foreign == 14
        assert rx.mismatched == 2 and rx.processed == 0 and rx.error is None
        # a good frame still goes through once its telemetry brackets it
        h.send_state(350)
        _send(rx, _frame(2, 4, 400))
        clock.sleep_until(clock.now() + 0.1)
        h.send_state(450)
        clock.notify()
        _settle(clock, rx, lambda: rx.processed == 1)
        assert rx.error is None
    finally:
        rx.stop()


def test_frames_before_the_vehicle_is_found_are_early_not_lost(clock):
    rx = _receiver(clock)
    try:
        _send(rx, _frame(1, 0, 100))  # not attached yet (preflight)
        _settle(clock, rx, lambda: rx.assembler.counts.frames == 1)
        t0 = clock.now()
        assert clock.wait_for(lambda: rx.early == 1, t0 + 2 * MATCH_WAIT)
        h = FakeHandle()
        rx.attach(h, RoomFrame())
        h.send_state(1000)
        _send(rx, _frame(1, 1, 900))  # before the first sample the station has: early too
        _settle(clock, rx, lambda: rx.early == 2)
        assert rx.unmatched == rx.processed == 0
    finally:
        rx.stop()


def test_a_frame_without_telemetry_after_it_is_dropped_after_the_wait(clock):
    rx = _receiver(clock)
    h = FakeHandle()
    rx.attach(h, RoomFrame())
    try:
        h.send_state(1000)
        _send(rx, _frame(1, 0, 1500))  # after the newest sample: waits for the next one
        _settle(clock, rx, lambda: rx.assembler.counts.frames == 1)
        t0 = clock.now()
        assert clock.wait_for(lambda: rx.unmatched == 1, t0 + 2 * MATCH_WAIT)
        assert clock.now() - t0 == pytest.approx(MATCH_WAIT, abs=0.01)
        h.send_state(1600)
        _send(rx, _frame(1, 1, 1550))  # between two samples: processed
        _settle(clock, rx, lambda: rx.processed == 1)
        _send(rx, _frame(1, 2, 500))  # before every sample kept: dropped at once
        t0 = clock.now()
        _settle(clock, rx, lambda: rx.unmatched == 2)
        assert clock.now() == t0 and rx.processed == 1 and rx.early == 0
    finally:
        rx.stop()


@pytest.mark.parametrize("delay", [0.0, 0.1, 0.25])
def test_the_added_video_delay_holds_each_frame_that_long_before_it_is_detected(clock, delay):
    rx = _receiver(clock, delay=delay)
    h = FakeHandle()
    rx.attach(h, RoomFrame())
    try:
        h.send_state(1000)
        clock.sleep_until(clock.now() + 0.05)
        h.send_state(1200)  # the frame's telemetry is there before it: only the delay waits
        clock.notify()
        clock.sleep_until(clock.now() + 0.05)
        _send(rx, _frame(1, 0, 1100))
        _settle(clock, rx, lambda: rx.assembler.counts.frames == 1)
        t0 = clock.now()
        _settle(clock, rx, lambda: rx.processed == 1)
        assert clock.now() - t0 == pytest.approx(delay, abs=0.01)
        assert rx.unmatched == rx.early == 0
    finally:
        rx.stop()


def test_a_video_port_in_use_is_one_line(clock):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(UsageError, match=f"vehicle\\[0\\].video: port {port} .* in use"):
            VideoReceiver(1, ("127.0.0.1", port), CameraSpec(), Scene.room(), clock,
                          "vehicle[0].video")  # fmt: skip


def test_telemetry_is_interpolated_at_the_frame_time():
    h = FakeHandle()
    hist = TelemetryHistory(h, RoomFrame())
    h.send_state(1000, ned=(0.0, 0.0, -2.0), yaw=np.pi / 2)
    hist.poll()
    assert hist.at(1100) == "wait"
    h.send_state(1200, ned=(2.0, 4.0, -2.0), yaw=np.pi / 2 - 0.2)
    assert hist.poll() and not hist.poll()
    q, v, att = hist.at(1050)
    # NED (n, e, d) = (0.5, 1, -2) is room (x = e, y = n, z = -d) = (1, 0.5, 2)
    assert np.allclose(q, [1.0, 0.5, 2.0])
    assert np.allclose(v, [1.0, 0.0, 0.0])  # v_ned (0, 1, 0): east
    from flocking.quad.rotation import yaw_of

    assert yaw_of(att[None])[0] == pytest.approx(0.05, abs=1e-3)  # room heading 0 -> 0.2
    assert hist.at(999) == "gone"


def _spin(duration=1.0, dt=1e-4):
    """A body turning at the rates ``w(t)`` (FLU, rad/s, changing as a quadrotor's do),
    integrated finely: ``(t (k,), q (k, 4), w (k, 3))``."""
    from flocking.quad import rotation

    def w_of(t):
        return np.array([1.5 * np.sin(7 * t), np.cos(5 * t), 0.8 * np.sin(3 * t + 1)])

    ts = np.arange(0.0, duration + dt / 2, dt)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    qs = []
    for t in ts:
        qs.append(q)
        w = w_of(t + dt / 2) * dt
        a = np.linalg.norm(w)
        step = np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * w / a])
        q = rotation.normalize(rotation.multiply(q, step))
    return ts, np.array(qs), np.array([w_of(t) for t in ts])


def _angle_deg(a, b):
    return np.degrees(2 * np.arccos(np.clip(abs(a @ b), 0.0, 1.0)))


def test_the_attitude_between_samples_follows_the_body_rates():
    ts, qs, ws = _spin()
    k = 1000  # samples 0.1 s apart, as 10 Hz ATTITUDE
    herm, lin = [], []
    for k0 in range(0, len(ts) - k, k):
        k1 = k0 + k
        for j in range(k0, k1 + 1, 50):
            q = attitude_between(ts[k0], qs[k0], ws[k0], ts[k1], qs[k1], ws[k1], ts[j])
            herm.append(_angle_deg(q, qs[j]))
            s = (ts[j] - ts[k0]) / (ts[k1] - ts[k0])
            ql = (1 - s) * qs[k0] + s * qs[k1]
            lin.append(_angle_deg(ql / np.linalg.norm(ql), qs[j]))
    assert max(herm) < 0.05  # [deg] a tenth of a pixel at 160 x 120 (f = 80 px)
    assert max(lin) > 10 * max(herm)  # the linear interpolation it replaced
    # at the samples themselves, exactly the samples
    assert _angle_deg(attitude_between(0.0, qs[0], ws[0], 0.1, qs[k], ws[k], 0.1), qs[k]) < 1e-6


def test_a_constant_body_rate_is_followed_exactly():
    from flocking.quad import rotation

    w = np.array([0.3, -0.8, 1.1])
    q0 = rotation.normalize(np.array([0.9, 0.1, -0.3, 0.2]))

    def at(t):
        a = np.linalg.norm(w) * t
        return rotation.multiply(
            q0, np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * w / np.linalg.norm(w)])
        )

    for t in (0.0, 0.02, 0.05, 0.09, 0.1):
        assert _angle_deg(attitude_between(0.0, q0, w, 0.1, at(0.1), w, t), at(t)) < 1e-6


def test_the_history_interpolates_the_attitude_with_its_body_rates():
    """ATTITUDE's rates (FRD) are used: a body yawing at a constant rate between two samples is
    at the rate's angle in between, which the linear interpolation of the quaternion is not when
    the two samples disagree with a straight path (here: the second sample yawed further, and
    the rates say the yaw rate rose)."""
    from flocking.quad.rotation import yaw_of

    h = FakeHandle()
    hist = TelemetryHistory(h, RoomFrame())
    # room heading = pi/2 - NED yaw; NED yaw rate r (FRD, +r clockwise from above) is room -r
    h.send_state(1000, euler=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0))
    hist.poll()
    h.send_state(1100, euler=(0.0, 0.0, 0.1), rates=(0.0, 0.0, 2.0))
    hist.poll()
    att = hist.at(1050)[2]
    # yaw(t) with yaw rate rising linearly from 0 to 2 rad/s over 0.1 s: 0.1 rad at the end
    # (10 t^2), 0.025 rad half-way; the linear interpolation would say 0.05
    assert np.pi / 2 - yaw_of(att[None])[0] == pytest.approx(0.025, abs=1e-3)


# --- the stall policy -------------------------------------------------------------------------
class FakeFleet:
    def __init__(self, n=3):
        self.n = n
        self.handles = [SimpleNamespace(sysid=i + 1) for i in range(n)]
        self.t = 0.0
        self.q = np.arange(3 * n, dtype=float).reshape(n, 3)
        self.sent: list[Setpoint] = []

    def clock(self):
        return self.t

    def observe(self):
        return SimpleNamespace(t=self.t, q=self.q.copy())

    def command(self, sp):
        self.sent.append(sp)

    def land(self, timeout):
        return "landed"


class FakeVideo:
    def __init__(self, n=3):
        self.silent = np.zeros(n)

    def silent_for(self):
        return self.silent.copy()

    def obstacles(self):
        return "spheres"


def _guided(n=3):
    return Setpoint(position=np.full((n, 3), 9.0), velocity=np.ones((n, 3)),
                    acceleration=np.ones((n, 3)), yaw=np.zeros(n))  # fmt: skip


def test_a_stalled_vehicle_holds_where_it_was_until_its_video_is_back():
    fleet, vid = FakeFleet(), FakeVideo()
    cf = VideoFleet(fleet, vid, timeout=1.0)
    assert cf.perceived_obstacles() == "spheres" and cf.land(1.0) == "landed"
    cf.observe()
    cf.command(_guided())
    assert np.array_equal(fleet.sent[-1].position, np.full((3, 3), 9.0))  # all fly on
    vid.silent[1] = 1.0  # at the timeout: still flying on its last obstacles
    cf.command(_guided())
    assert np.isfinite(fleet.sent[-1].velocity).all()
    held = fleet.q[1].copy()
    vid.silent[1] = 1.05
    fleet.t = 5.0
    cf.command(_guided())
    fleet.q[1] += 0.3  # it drifts a little: the hold point stays where it was declared
    cf.observe()
    cf.command(_guided())
    sp = fleet.sent[-1]
    assert np.array_equal(sp.position[1], held)
    assert np.isnan(sp.velocity[1]).all() and np.isnan(sp.acceleration[1]).all()
    assert np.isnan(sp.yaw[1])
    assert np.isfinite(sp.velocity[[0, 2]]).all() and (sp.position[[0, 2]] == 9.0).all()
    vid.silent[1] = 0.0
    fleet.t = 7.0
    cf.command(_guided())
    assert np.isfinite(fleet.sent[-1].velocity).all()
    assert [(e["t"], e["sysid"], e["what"]) for e in cf.stalls] == [
        (5.0, 2, "video stalled"), (7.0, 2, "video back")]  # fmt: skip


def test_a_hold_row_in_a_velocity_only_setpoint():
    sp = Setpoint(position=None, velocity=np.ones((2, 3)), acceleration=None, yaw=None)
    out = hold_rows(sp, np.array([True, False]), np.array([[1.0, 2.0, 3.0], [0, 0, 0]]), 2)
    assert np.array_equal(out.position[0], [1, 2, 3]) and np.isnan(out.position[1]).all()
    assert np.isnan(out.velocity[0]).all() and (out.velocity[1] == 1).all()
    assert out.acceleration is None and out.yaw is None
