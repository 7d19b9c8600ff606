"""The station's side of the video links (issue 19): one UDP port per vehicle, where its
camera frames arrive (:mod:`flocking.mavlink.video`), and on each the detector and tracker of
:mod:`flocking.perception` run as in the simulator.

Per vehicle (:class:`VideoReceiver`), in one I/O loop paced by the station's clock:

1. datagrams are read and assembled (:class:`~flocking.mavlink.video.FrameAssembler`:
   corrupt, foreign, late and lost ones are counted and dropped); a frame whose size or field
   of view is not the mission's camera (``[perception]``) is dropped (``mismatched``);
2. a frame is matched with the vehicle's telemetry by ``time_boot_ms``: its attitude (ATTITUDE,
   as a room-frame quaternion) and its position and velocity (LOCAL_POSITION_NED, room frame),
   each interpolated between the two samples around the frame's time: the position and
   velocity linearly, the attitude by the cubic Hermite of :func:`attitude_between` on
   ATTITUDE's body rates (linear interpolation of the quaternion between 10 Hz samples was
   off by 0.4 deg at the 90th percentile and up to 2.8 deg in a formation flight, that is
   0.5-4 px of false flow at 160 x 120, where the detector's threshold is 0.5 px). A frame
   waits for the sample after it for at most :data:`MATCH_WAIT` s of mission time, then is
   dropped (``unmatched``), as is a frame older than every sample kept; frames that come
   before the vehicle is found (preflight), or before its first telemetry sample, are
   dropped too (``early``, not a loss);
   with ``perception.delay`` > 0 (the issue's added video delay), a frame is held that long
   of mission time after it arrived before it is matched and detected, as the simulator's
   :class:`~flocking.perception.fleet.CameraFleet` holds it (the wait for its telemetry
   counts from then);
3. the matched frame goes to the vehicle's :class:`~flocking.perception.detector.SphereDetector`
   (it knows the room's planes only) and :class:`~flocking.perception.tracker.SphereTracker`;
   after a gap of more than :data:`GAP_RESET` s between frames the detector forgets its past
   frames (no flow is measured across a gap), the tracker keeps its tracks.

:meth:`VideoLinks.obstacles` merges every vehicle's confirmed tracks as the simulator does
(:func:`~flocking.perception.fleet.merge_confirmed`, with the scenario's ``margin``).
:meth:`VideoLinks.silent_for` is how long each vehicle's video has been silent (no frame
processed): the stall policy (:mod:`flocking.gcs.video_fleet`) acts on it.

The telemetry is read from the vehicle's :class:`~flocking.gcs.vehicle_handle.VehicleHandle`
(``latest``), polled by the loop at every round: on a lockstep clock every message delivered
makes every I/O loop poll again before mission time moves, so no sample is missed.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import math
import select
import socket
import threading
from collections import deque

import numpy as np

from flocking.base.clock import INF, Clock
from flocking.base.errors import UsageError
from flocking.mavlink import video
from flocking.mavlink.frames import RoomFrame
from flocking.model.obstacles import Obstacles
from flocking.perception.camera import CameraSpec
from flocking.perception.detector import SphereDetector
from flocking.perception.fleet import PerceptionLog, merge_confirmed
from flocking.perception.scene import Scene
from flocking.perception.tracker import SphereTracker, detect_and_track
from flocking.quad import rotation

#: [s] mission time a frame waits for the telemetry sample after it
MATCH_WAIT = 0.5
#: [s] vehicle time between two frames processed after which the detector starts afresh
GAP_RESET = 0.5
#: telemetry samples kept per stream (10 s at 20 Hz)
HISTORY = 200
POLL = 0.005  # [s] wall: longest wait for a datagram on a wall clock
RCVBUF = 4 * 2**20  # [B] receive buffer asked for: 7 s of a 160 x 120 camera at 30 fps


def _room_quaternion(roll: float, pitch: float, heading: float) -> np.ndarray:
    """FLU body -> room quaternion from ArduPilot's roll, pitch (FRD) and the room heading
    [rad]: ``yaw(heading) pitch(y, -pitch) roll(x, roll)``."""
    q = rotation.multiply(
        rotation.from_axis_angle(np.array([[0.0, 1.0, 0.0]]), np.array([-pitch])),
        rotation.from_axis_angle(np.array([[1.0, 0.0, 0.0]]), np.array([roll])),
    )
    return rotation.multiply(rotation.from_yaw(np.array([heading])), q)[0]


def attitude_between(
    t0: float, q0: np.ndarray, w0: np.ndarray, t1: float, q1: np.ndarray, w1: np.ndarray,
    t: float,
) -> np.ndarray:  # fmt: skip
    """The attitude at ``t`` between two samples with their body rates.

    The cubic Hermite in the tangent space at ``q0``,

        q(t) = q0 exp(r(s)),   s = (t - t0) / T,   T = t1 - t0,
        r(s) = h10(s) T w0 + h01(s) theta + h11(s) T R(d) w1,   d = q0^-1 q1,  theta = log d,

    with ``h10 = s^3 - 2 s^2 + s``, ``h01 = -2 s^3 + 3 s^2``, ``h11 = s^3 - s^2``: it passes
    through both samples with body rate ``w0`` at ``t0`` and ``w1`` at ``t1`` (``R(d) w1`` is
    ``w1`` in ``q0``'s body axes), and is exact for a constant body rate.

    Parameters
    ----------
    t0, t1, t : float, [s]
    q0, q1 : (4,) ndarray
        Body -> room quaternions (scalar first).
    w0, w1 : (3,) ndarray, [rad/s]
        Body rates (FLU) at ``t0`` and ``t1``.

    Returns
    -------
    (4,) ndarray
    """
    big_t = t1 - t0
    if big_t <= 0:
        return q0
    s = (t - t0) / big_t
    d = rotation.multiply(rotation.conjugate(q0), q1)
    theta = rotation.to_rotvec(d)
    w1_0 = rotation.to_matrix(d) @ w1
    r = ((s**3 - 2 * s**2 + s) * big_t * w0 + (-2 * s**3 + 3 * s**2) * theta
         + (s**3 - s**2) * big_t * w1_0)  # fmt: skip
    return rotation.normalize(rotation.multiply(q0, rotation.from_rotvec(r)))


class TelemetryHistory:
    """One vehicle's recent ATTITUDE and LOCAL_POSITION_NED, room frame, by ``time_boot_ms``.

    Parameters
    ----------
    handle : VehicleHandle
    room : RoomFrame
        The vehicle's NED frame in the room.
    """

    def __init__(self, handle, room: RoomFrame) -> None:
        self.handle = handle
        self.room = room
        self.att: deque[tuple[int, np.ndarray]] = deque(maxlen=HISTORY)  # (q, w_FLU) (7,)
        self.pos: deque[tuple[int, np.ndarray]] = deque(maxlen=HISTORY)  # (q, v) stacked (6,)

    def poll(self) -> bool:
        """Take the handle's newest samples; True if one was new."""
        new = False
        a = self.handle.latest.get("ATTITUDE")
        if a is not None and (not self.att or a.time_boot_ms > self.att[-1][0]):
            heading = float(self.room.yaw_to_room(a.yaw))
            # body rates (p, q, r) FRD -> FLU (p, -q, -r); the room's yaw offset does not
            # change body rates. NaN: a message without them (linear interpolation then)
            rates = [getattr(a, k, math.nan) for k in ("rollspeed", "pitchspeed", "yawspeed")]
            w = np.array([rates[0], -rates[1], -rates[2]], dtype=float)
            q = _room_quaternion(a.roll, a.pitch, heading)
            self.att.append((int(a.time_boot_ms), np.concatenate([q, w])))
            new = True
        lp = self.handle.latest.get("LOCAL_POSITION_NED")
        if lp is not None and (not self.pos or lp.time_boot_ms > self.pos[-1][0]):
            q = self.room.pos_to_room((lp.x, lp.y, lp.z))
            v = self.room.vec_to_room((lp.vx, lp.vy, lp.vz))
            self.pos.append((int(lp.time_boot_ms), np.concatenate([q, v])))
            new = True
        return new

    @staticmethod
    def _bracket(samples: deque, tms: int):
        """The two samples ``(t0, x0, t1, x1)`` around ``tms`` (the same one twice when it
        falls on one), "wait" (none after it yet) or "gone" (older than every sample)."""
        if not samples or samples[-1][0] < tms:
            return "wait"
        if samples[0][0] > tms:
            return "gone"
        for (t0, x0), (t1, x1) in zip(samples, list(samples)[1:], strict=False):
            if t0 <= tms <= t1:
                return t0, x0, t1, x1
        t, x = samples[-1]  # tms equals the only sample's time
        return t, x, t, x

    @staticmethod
    def _linear(t0, x0, t1, x1, tms):
        w = 0.0 if t1 == t0 else (tms - t0) / (t1 - t0)
        return (1.0 - w) * x0 + w * x1

    def at(self, tms: int):
        """``(q (3,), v (3,), att (4,))`` at vehicle time ``tms`` [ms], or "wait" / "gone"."""
        ab = self._bracket(self.att, tms)
        pb = self._bracket(self.pos, tms)
        for x in (ab, pb):
            if isinstance(x, str):
                return x
        pv = self._linear(*pb, tms)
        t0, a0, t1, a1 = ab
        if np.isfinite(a0[4:]).all() and np.isfinite(a1[4:]).all():
            att = attitude_between(t0 / 1e3, a0[:4], a0[4:], t1 / 1e3, a1[:4], a1[4:], tms / 1e3)
        else:
            att = self._linear(t0, a0[:4], t1, a1[:4] * np.sign(a0[:4] @ a1[:4] or 1.0), tms)
        if np.dot(att, att) == 0:
            return "gone"
        return pv[:3], pv[3:], att / np.linalg.norm(att)


class VideoReceiver:
    """One vehicle's video port, its frames matched and detected (module docstring).

    The UDP socket is bound when made (a port in use is a one-line
    :class:`~flocking.base.errors.UsageError` naming ``source``, before anything flies);
    :meth:`attach` gives it the vehicle's telemetry, :meth:`start` its I/O loop.

    Parameters
    ----------
    sysid : int
        The vehicle whose frames are taken.
    address : (host, port)
    spec : CameraSpec
        The mission's camera.
    room : Scene
        The known planes.
    clock : Clock
    source : str
        Names the mission key in errors (``mission.toml: vehicle[0].video``).
    delay : float, [s mission]
        Added video delay: a frame is held this long after it arrived (``perception.delay``).
    """

    def __init__(
        self,
        sysid: int,
        address: tuple[str, int],
        spec: CameraSpec,
        room: Scene,
        clock: Clock,
        source: str = "video",
        delay: float = 0.0,
    ) -> None:
        if not delay >= 0.0:
            raise ValueError(f"delay: must be >= 0 s, got {delay!r}")
        self.delay = float(delay)
        self.sysid = int(sysid)
        self.address = address
        self.spec = spec
        self.clock = clock
        self.assembler = video.FrameAssembler(sysid)
        self.detector = SphereDetector(spec, room.planes_only())
        self.tracker = SphereTracker(spec)
        self.history: TelemetryHistory | None = None
        self.log = PerceptionLog(frames=[0])
        self.mismatched = 0
        self.unmatched = 0
        self.early = 0  # frames that came before :meth:`attach`
        self.processed = 0
        self.last_frame: float | None = None  # clock time of the last frame processed
        self.first_datagram: float | None = None
        self.arrivals: list[tuple[float, int]] = []  # (clock time, bytes so far) per frame
        self._last_t: float | None = None  # vehicle time of the last frame processed [s]
        self._pending: deque[tuple[video.VideoFrame, float]] = deque()  # (frame, due)
        self._confirmed: list = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._io = None
        self.error: BaseException | None = None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):  # room for bursts (the kernel may cap it)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
        try:
            self.sock.bind(address)
        except OSError as exc:
            self.sock.close()
            host, port = address
            if exc.errno == errno.EADDRINUSE:
                why = f"port {port} on {host} is in use; stop what holds it or choose another"
            else:
                why = f"cannot listen on {host}:{port}: {exc.strerror or exc}"
            raise UsageError(source, why) from None
        self.sock.setblocking(False)

    @property
    def text(self) -> str:
        """``HOST:PORT``."""
        return f"{self.address[0]}:{self.address[1]}"

    def attach(self, handle, room: RoomFrame) -> None:
        """Match frames with this vehicle's telemetry from now on."""
        with self._lock:
            self.history = TelemetryHistory(handle, room)
        self.clock.notify()

    def start(self) -> VideoReceiver:
        """Start the I/O loop; returns the receiver."""
        self._io = self.clock.io(f"video {self.sysid}", POLL)
        self._thread = threading.Thread(target=self._run, name=f"video {self.sysid}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop and close the socket."""
        self._stop.set()
        if self._io is not None:
            self._io.close()
        if self._thread is not None and self._thread.is_alive():
            self._thread.join(2.0)
        with contextlib.suppress(OSError):
            self.sock.close()

    def confirmed(self) -> list:
        """Copies of the tracker's confirmed tracks after the last frame processed."""
        with self._lock:
            return list(self._confirmed)

    # ------------------------------------------------------------------ the I/O loop
    def _read(self, timeout: float) -> bool:
        got = False
        try:
            ready, _, _ = select.select([self.sock], [], [], timeout)
            while ready:
                data = self.sock.recv(65536)
                got = True
                if self.first_datagram is None:
                    self.first_datagram = self.clock.now()
                frame = self.assembler.push(data)
                if frame is not None:
                    self.arrivals.append((self.clock.now(), self.assembler.counts.bytes))
                    self._take(frame)
                ready, _, _ = select.select([self.sock], [], [], 0.0)
        except (BlockingIOError, InterruptedError):
            pass
        return got

    def _take(self, frame: video.VideoFrame) -> None:
        s = self.spec
        if frame.image.shape != (s.height, s.width) or abs(frame.hfov_deg - s.hfov_deg) > 0.01:
            self.mismatched += 1
            return
        self._pending.append((frame, self.clock.now() + self.delay))

    def _process(self) -> bool:
        """Match and detect every pending frame that can be; True if any was handled."""
        hist = self.history
        done = False
        now = self.clock.now()
        while self._pending:
            frame, due = self._pending[0]
            if now < due:
                break  # the added video delay (as the wake below)
            got = "wait" if hist is None else hist.at(frame.time_boot_ms)
            if got == "wait" and now < due + MATCH_WAIT:  # (as the wake below)
                break
            self._pending.popleft()
            done = True
            if hist is None or (got == "gone" and self.processed == 0):
                self.early += 1  # before the vehicle was found, or its first sample: no loss
                continue
            if isinstance(got, str):
                self.unmatched += 1
                continue
            q, v, att = got
            t = frame.time_boot_ms / 1000.0
            if self._last_t is not None and t - self._last_t > GAP_RESET:
                self.detector.reset()  # no flow across a gap in the video
            self._last_t = t
            _, conf = detect_and_track(self.detector, self.tracker, t, frame.image, q, att, v)
            with self._lock:
                self._confirmed = [copy.deepcopy(tr) for tr in conf]
                self.processed += 1
                self.last_frame = now
                lg = self.log
                lg.frames[0] += 1
                for tr in conf:
                    lg.t.append(now)
                    lg.t_seen.append(now)
                    lg.vehicle.append(0)
                    lg.ident.append(tr.ident)
                    lg.center.append(np.array(tr.center))
                    lg.radius.append(float(tr.radius))
                    lg.sigma.append(float(tr.sigma_center))
                    lg.q_true.append(np.array(q))  # reported: the station knows no truth
                    lg.p_true.append(np.array(v))
        return done

    def _wake(self) -> float:
        """[s mission] when the oldest pending frame is due, or its wait for telemetry ends."""
        if not self._pending:
            return INF
        due = self._pending[0][1]
        return due if self.clock.now() < due else due + MATCH_WAIT

    def _run(self) -> None:
        io = self._io
        try:
            while not self._stop.is_set():
                token = io.begin()
                busy = self._read(io.read_timeout)
                if self.history is not None:
                    busy = self.history.poll() or busy
                busy = self._process() or busy
                wake = self._wake()
                io.end(token, busy, wake)
        except Exception as exc:  # the loop must not die silently
            self.error = exc
        finally:
            io.close()


class VideoLinks:
    """Every vehicle's :class:`VideoReceiver` and the obstacles they confirmed.

    Parameters
    ----------
    receivers : list of VideoReceiver
        In the mission's vehicle order.
    margin : float, [m]
        Added to every merged radius (the scenario's ``perception.margin``).
    inflate : float
        Sigmas of the centre added too (as the simulator's ``perception.fleet.CameraFleet``).
    """

    def __init__(self, receivers: list[VideoReceiver], margin: float, inflate: float = 1.0):
        self.receivers = list(receivers)
        self.margin = float(margin)
        self.inflate = float(inflate)
        self.floor = self.receivers[0].tracker.params.floor if self.receivers else 0.05
        self.clock = self.receivers[0].clock if self.receivers else None
        self.merged: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._obstacles = Obstacles.none(3)

    @classmethod
    def open(cls, mission, clock: Clock) -> VideoLinks:
        """Bind every vehicle's video port of ``mission`` (``[[vehicle]] video``); a port that
        cannot be bound closes the others and raises its one-line UsageError."""
        pt = mission.scenario.perception
        room = Scene.room()
        made: list[VideoReceiver] = []
        try:
            for k, v in enumerate(mission.vehicles):
                src = f"{mission.source}: vehicle[{k}].video"
                addr = video.parse_address(v.video, src)
                made.append(VideoReceiver(v.sysid, addr, pt.spec, room, clock, src, pt.delay))
        except BaseException:
            for r in made:
                r.stop()
            raise
        return cls(made, pt.margin)

    def start(self) -> VideoLinks:
        """Start every receiver's loop."""
        for r in self.receivers:
            r.start()
        return self

    def stop(self) -> None:
        """Stop every receiver."""
        for r in self.receivers:
            r.stop()

    def attach(self, handles, rooms: list[RoomFrame]) -> None:
        """Match each vehicle's frames with its telemetry (handles and frames in mission order)."""
        for r, h, room in zip(self.receivers, handles, rooms, strict=True):
            r.attach(h, room)

    def wait_first_frames(self, timeout: float) -> list[int]:
        """Wait up to ``timeout`` [s mission] for a processed frame from every vehicle; the
        system ids still without one."""
        c = self.receivers[0].clock
        c.wait_for(lambda: all(r.processed for r in self.receivers), c.now() + timeout)
        return [r.sysid for r in self.receivers if not r.processed]

    def silent_for(self) -> np.ndarray:
        """[s mission] since each vehicle's last frame processed (inf: none yet)."""
        now = self.clock.now() if self.clock is not None else 0.0
        return np.array(
            [np.inf if r.last_frame is None else now - r.last_frame for r in self.receivers]
        )

    def obstacles(self) -> Obstacles:
        """The merged confirmed spheres of every vehicle, for the guidance."""
        tracks = [tr for r in self.receivers for tr in r.confirmed()]
        centers, radii = merge_confirmed(tracks, self.floor, self.margin, self.inflate)
        new = Obstacles.from_lists(
            3, [(list(c), float(r)) for c, r in zip(centers, radii, strict=True)]
        )
        if not new.same_as(self._obstacles):
            self._obstacles = new
            now = self.clock.now() if self.clock is not None else 0.0
            self.merged.append((now, centers, radii))
        return self._obstacles

    def perception_log(self, t0: float) -> PerceptionLog:
        """Every receiver's rows as one :class:`PerceptionLog`, times from clock time ``t0``."""
        out = PerceptionLog(frames=[r.log.frames[0] for r in self.receivers])
        for i, r in enumerate(self.receivers):
            lg = r.log
            out.t += [t - t0 for t in lg.t]
            out.t_seen += [t - t0 for t in lg.t_seen]
            out.vehicle += [i] * len(lg.t)
            out.ident += lg.ident
            out.center += lg.center
            out.radius += lg.radius
            out.sigma += lg.sigma
            out.q_true += lg.q_true
            out.p_true += lg.p_true
        out.merged = [(t - t0, c, r) for t, c, r in self.merged]
        return out

    def metrics(self, t_start: float, t_end: float) -> list[dict]:
        """Per vehicle: its address, the assembler's counts, frames processed, dropped ones,
        and the bytes per second [B/s] received between clock times ``t_start`` and
        ``t_end`` (the whole link's count over that span)."""
        span = max(t_end - t_start, 1e-9)
        out = []
        for r in self.receivers:
            c = r.assembler.counts.as_dict()
            rate = None
            if len(r.arrivals) > 1:
                t, b = np.array(r.arrivals, dtype=float).T
                rate = float(np.interp(t_end, t, b) - np.interp(t_start, t, b)) / span
            out.append({
                "sysid": r.sysid, "address": r.text, **c, "processed": r.processed,
                "mismatched": r.mismatched, "unmatched": r.unmatched, "early": r.early,
                "bytes_per_s": rate,
            })  # fmt: skip
        return out


__all__ = ["MATCH_WAIT", "TelemetryHistory", "VideoLinks", "VideoReceiver", "attitude_between"]
