"""One vehicle as the ground station sees it: its latest messages, and commands sent with
their acknowledgement, timeouts and retries. A handle only queues messages on its link; the
link's I/O thread does all reading and writing."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

from flocking.base.clock import Clock, WallClock
from flocking.mavlink import param_codec, signing
from flocking.mavlink.mav import COPTER_MODE_NAMES, COPTER_MODES, FORCE_MAGIC, mavlink

M = mavlink


class CommandTimeout(TimeoutError):
    """No COMMAND_ACK (or reply) after every retry."""


class ParamRefused(RuntimeError):
    """The vehicle answered a parameter request with PARAM_ERROR."""

    def __init__(self, sysid: int, name: str, error: int):
        kind = M.enums["MAV_PARAM_ERROR"].get(error)
        why = kind.name if kind is not None else f"error {error}"
        super().__init__(f"vehicle {sysid}: parameter {name} refused: {why}")
        self.name = name
        self.error = error


class CommandRefused(RuntimeError):
    """The vehicle answered, with a result other than MAV_RESULT_ACCEPTED."""

    def __init__(self, command: int, result: int):
        name = M.enums["MAV_RESULT"][result].name if result in M.enums["MAV_RESULT"] else result
        super().__init__(f"command {command} refused: {name}")
        self.command = command
        self.result = result


@dataclass(frozen=True)
class CommandResult:
    """The answer to a COMMAND_LONG.

    Attributes
    ----------
    command : int
        The MAV_CMD.
    result : int
        The MAV_RESULT of the last ACK.
    attempts : int
        Sends until the ACK.
    seconds : float, [s]
        Wall time from the first send to the ACK.
    effect_seen : bool
        A retry was refused, but the first attempt's effect is seen.
    """

    command: int
    result: int
    attempts: int
    seconds: float  # wall time from the first send to the ACK
    effect_seen: bool = False  # a retry was refused, but the first attempt's effect is seen

    @property
    def accepted(self) -> bool:
        """Whether the command was accepted, or its effect seen."""
        return self.result == M.MAV_RESULT_ACCEPTED or self.effect_seen


class VehicleHandle:
    """The station's view of vehicle ``sysid`` heard on ``link``.

    Parameters
    ----------
    link : Link
    sysid : int
    compid : int
    clock : Clock or None
        Mission time (the link's clock when None); every time a handle keeps is on it.
    """

    #: defaults of every request's timeout per attempt [s, wall: a link's round trip, as
    #: mission time ``clock.from_wall``] and extra attempts
    timeout = 1.0
    retries = 3

    def __init__(
        self, link, sysid: int, compid: int = M.MAV_COMP_ID_AUTOPILOT1, clock: Clock | None = None
    ):
        self.link = link
        if clock is None:
            clock = getattr(link, "clock", None) or WallClock()
        self.clock = clock
        self.sysid = sysid
        self.compid = compid
        self._cond = threading.Condition()
        self.latest: dict[str, object] = {}
        self.heard_at: dict[str, float] = {}  # message type -> mission time it last came
        self.params: dict[str, float] = {}  # decoded values (see param_codec)
        self.param_types: dict[str, int] = {}  # MAV_PARAM_TYPE the vehicle gave each one
        self.param_errors: dict[str, int] = {}  # PARAM_ERROR codes, by parameter name
        self.other_components: dict[int, int] = {}  # messages from components not ``compid``
        self._acks: deque = deque(maxlen=64)
        self.texts: deque = deque(maxlen=32)  # (mission time, severity, STATUSTEXT text)
        self._seq = 0  # counts deliveries, so waits see only what came after them
        self._origin_seq = 0  # self._seq of the last GPS_GLOBAL_ORIGIN
        self.last_heard = clock.now()
        self.received = 0
        self._last_seq: int | None = None
        self.seq_backwards = 0  # sequence numbers repeated or gone back: two senders, one id
        # a clock that keeps pace with the vehicles' own (flocking.base.vehicle_clock)
        self._observe = getattr(clock, "observe", None)

    def __repr__(self) -> str:
        return f"VehicleHandle(sysid={self.sysid}, link={self.link.url!r})"

    # --- from the I/O thread ------------------------------------------------------------
    def deliver(self, msg) -> None:
        """Take one message from this system. Only the autopilot component (``compid``) makes
        the vehicle's state: a camera, gimbal or companion computer on the same system id
        sends heartbeats of its own (not armed, no mode), which must not be read as the
        vehicle's."""
        if msg.get_srcComponent() != self.compid:
            with self._cond:
                c = msg.get_srcComponent()
                self.other_components[c] = self.other_components.get(c, 0) + 1
            return
        with self._cond:
            kind = msg.get_type()
            self.latest[kind] = msg
            self.last_heard = self.heard_at[kind] = self.clock.now()
            self.received += 1
            self._seq += 1
            seq = msg.get_seq()
            # one sender's sequence only moves forward (by 1, or more after losses)
            if self._last_seq is not None and not 0 < (seq - self._last_seq) % 256 < 128:
                self.seq_backwards += 1
            self._last_seq = seq
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None and self._observe is not None:
                self._observe(self, boot_ms / 1000.0)
            if kind == "COMMAND_ACK":
                self._acks.append((self._seq, msg))
            elif kind == "PARAM_VALUE":
                self.param_types[msg.param_id] = msg.param_type
                self.params[msg.param_id] = param_codec.decode(
                    msg.param_value, msg.param_type, self.param_encoding
                )
            elif kind == "PARAM_ERROR":
                self.param_errors[msg.param_id] = msg.error
            elif kind == "GPS_GLOBAL_ORIGIN":
                self._origin_seq = self._seq
            elif kind == "STATUSTEXT":
                self.texts.append((self.last_heard, msg.severity, msg.text))
            self._cond.notify_all()
        self.clock.notify()

    # --- state --------------------------------------------------------------------------
    @property
    def heartbeat(self):
        """The latest HEARTBEAT, or None before the first."""
        return self.latest.get("HEARTBEAT")

    @property
    def param_encoding(self) -> str:
        """How this vehicle puts integers in param_value (``param_codec.C_CAST`` or
        ``BYTEWISE``), from its heartbeat and AUTOPILOT_VERSION."""
        return param_codec.encoding_of(self.heartbeat, self.latest.get("AUTOPILOT_VERSION"))

    @property
    def prearm_passing(self) -> bool | None:
        """Whether its newest SYS_STATUS says its pre-arm checks pass (the health bit
        MAV_SYS_STATUS_PREARM_CHECK, which ArduPilot reports); None without a SYS_STATUS or
        when it does not report that bit."""
        msg = self.latest.get("SYS_STATUS")
        bit = M.MAV_SYS_STATUS_PREARM_CHECK
        if msg is None or not msg.onboard_control_sensors_present & bit:
            return None
        return bool(msg.onboard_control_sensors_health & bit)

    @property
    def armed(self) -> bool:
        """Whether the latest heartbeat says armed."""
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str | None:
        """The flight mode's name from the latest heartbeat, or None before the first."""
        hb = self.heartbeat
        return None if hb is None else COPTER_MODE_NAMES.get(hb.custom_mode, str(hb.custom_mode))

    @property
    def in_air(self) -> bool:
        """Taking off or flying, per EXTENDED_SYS_STATE's landed state."""
        ext = self.latest.get("EXTENDED_SYS_STATE")
        return ext is not None and ext.landed_state in (
            M.MAV_LANDED_STATE_TAKEOFF,
            M.MAV_LANDED_STATE_IN_AIR,
        )

    @property
    def silence(self) -> float:
        """Mission seconds since anything was heard from the vehicle."""
        return self.clock.now() - self.last_heard

    def wait(self, predicate, timeout: float) -> bool:
        """Wait ``timeout`` [s] mission time until ``predicate(handle)`` holds after a
        delivery (checked with the handle's lock held)."""

        def holds() -> bool:
            with self._cond:
                return bool(predicate(self))

        return self.clock.wait_for(holds, self.clock.now() + timeout)

    # --- sending ------------------------------------------------------------------------
    def send(self, msg) -> None:
        """Queue ``msg`` on the vehicle's link."""
        self.link.send(msg)

    def command(
        self,
        command: int,
        *params: float,
        timeout: float | None = None,
        retries: int | None = None,
        check: bool = True,
        effect=None,
        effect_timeout: float = 3.0,
    ) -> CommandResult:
        """COMMAND_LONG and wait for its COMMAND_ACK, resending (confirmation + 1) on timeout.

        ArduPilot does not recognise a resent command: when an ACK is lost, the retry may be
        refused because the first attempt worked (a second NAV_TAKEOFF in the air fails). So a
        refusal of a retry counts as success when ``effect(handle)`` holds within
        ``effect_timeout`` (telemetry such as the heartbeat may come only once a second).

        Parameters
        ----------
        command : int, MAV_CMD
        params : up to 7 floats
        timeout : float, [s] wall time per attempt (a round trip; ``clock.from_wall`` of it)
        retries : int, extra attempts after the first
        check : bool, raise CommandRefused unless the result is ACCEPTED (or its effect seen)
        effect : callable(VehicleHandle) -> bool, or None
            The command's observable effect (armed, in the mode, taking off).
        effect_timeout : float, [s] wall time to wait for the effect after a refused retry

        Returns
        -------
        CommandResult
        """
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        p = list(params) + [0.0] * (7 - len(params))
        t0 = time.monotonic()
        for attempt in range(retries + 1):
            with self._cond:
                mark = self._seq
            self.send(M.MAVLink_command_long_message(self.sysid, self.compid, command, attempt, *p))
            ack = self._wait_ack(command, mark, timeout)
            if ack is not None:
                seen = (
                    attempt > 0
                    and ack.result != M.MAV_RESULT_ACCEPTED
                    and effect is not None
                    and self.wait(effect, self.clock.from_wall(effect_timeout))
                )
                res = CommandResult(
                    command, ack.result, attempt + 1, time.monotonic() - t0, bool(seen)
                )
                if check and not res.accepted:
                    raise CommandRefused(command, ack.result)
                return res
        raise CommandTimeout(
            f"vehicle {self.sysid}: no ACK for command {command} after {retries + 1} attempts"
        )

    def _wait_ack(self, command: int, mark: int, timeout: float):
        """The first final ACK of ``command`` after delivery ``mark``; IN_PROGRESS restarts
        the ``timeout`` [s wall] (None when it runs out)."""
        clock = self.clock
        found: list = []
        state = {"mark": mark, "end": clock.now() + clock.from_wall(timeout)}

        def answered() -> bool:
            with self._cond:
                for seq, ack in self._acks:
                    if seq > state["mark"] and ack.command == command:
                        if ack.result == M.MAV_RESULT_IN_PROGRESS:
                            state["end"] = clock.now() + clock.from_wall(timeout)
                            state["mark"] = seq
                            return True  # a new deadline: wait again
                        found.append(ack)
                        return True
            return False

        while clock.wait_for(answered, state["end"]):
            if found:
                return found[0]
        return None

    def _request(self, msg, got, timeout: float, retries: int, what: str):
        """Send ``msg`` until ``got(handle)`` holds after a delivery that followed the send."""
        timeout = self.timeout if timeout is None else timeout
        retries = self.retries if retries is None else retries
        for _ in range(retries + 1):
            with self._cond:
                mark = self._seq
            self.send(msg)
            wait = self.clock.from_wall(timeout)
            if self.wait(lambda h, mark=mark: h._seq > mark and got(h), wait):
                return
        raise CommandTimeout(f"vehicle {self.sysid}: no {what} after {retries + 1} attempts")

    def set_mode(self, name: str, **kw) -> CommandResult:
        """Switch to the flight mode ``name`` (GUIDED, LAND, ...); see :meth:`command`."""
        kw.setdefault("effect", lambda h: h.mode == name)
        return self.command(
            M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[name], **kw
        )

    def arm(self, force: bool = False, **kw) -> CommandResult:
        """Arm (``force``: skip the pre-arm checks); see :meth:`command`."""
        kw.setdefault("effect", lambda h: h.armed)
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_MAGIC if force else 0, **kw)

    def disarm(self, force: bool = False, **kw) -> CommandResult:
        """Disarm (``force``: also in flight); see :meth:`command`."""
        kw.setdefault("effect", lambda h: not h.armed)
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_MAGIC if force else 0, **kw)

    def takeoff(self, altitude: float, **kw) -> CommandResult:
        """MAV_CMD_NAV_TAKEOFF to ``altitude`` [m] above home (GUIDED, armed)."""
        kw.setdefault("effect", lambda h: h.in_air)
        return self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude, **kw)

    def land(self, **kw) -> CommandResult:
        """Switch to LAND; see :meth:`command`."""
        return self.set_mode("LAND", **kw)

    def set_message_interval(self, message_id: int, hz: float, **kw) -> CommandResult:
        """Rate of ``message_id`` [Hz]; 0 stops it."""
        return self.command(
            M.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / hz if hz > 0 else -1, **kw
        )

    def set_origin(
        self,
        lat: float,
        lon: float,
        alt: float,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> None:
        """SET_GPS_GLOBAL_ORIGIN [deg, deg, m], until the vehicle reports GPS_GLOBAL_ORIGIN."""
        msg = M.MAVLink_set_gps_global_origin_message(
            self.sysid, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3))
        )

        def same(h):
            o = h.latest.get("GPS_GLOBAL_ORIGIN")
            return (
                o is not None
                and abs(o.latitude - msg.latitude) <= 1
                and abs(o.longitude - msg.longitude) <= 1
            )

        self._request(msg, same, timeout, retries, "GPS_GLOBAL_ORIGIN")

    def unix_time(self, timeout: float | None = None) -> float | None:
        """The vehicle's own Unix time [s] (SYSTEM_TIME, asked for once; its GPS time), or
        None when it gives none."""
        timeout = self.timeout if timeout is None else timeout
        since = self.clock.now()
        try:
            res = self.command(
                M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_SYSTEM_TIME, timeout=timeout,
                retries=0, check=False,
            )  # fmt: skip
        except CommandTimeout:
            return None
        if res.result != M.MAV_RESULT_ACCEPTED:
            return None
        heard = self.wait(
            lambda h: h.heard_at.get("SYSTEM_TIME", -float("inf")) >= since,
            self.clock.from_wall(timeout),
        )
        if not heard:
            return None
        usec = self.latest["SYSTEM_TIME"].time_unix_usec
        return usec * 1e-6 if usec > 0 else None

    def text_since(self, since: float, prefixes: tuple[str, ...]) -> str | None:
        """The newest STATUSTEXT heard after mission time ``since`` that starts with one of
        ``prefixes`` (ArduPilot's "PreArm: ..." and "Arm: ..." say why arming was refused)."""
        with self._cond:
            for t, _, text in reversed(self.texts):
                if t >= since and text.startswith(prefixes):
                    return text
        return None

    def origin(self) -> tuple[float, float, float] | None:
        """The EKF origin the vehicle last reported (GPS_GLOBAL_ORIGIN), [deg, deg, m]."""
        o = self.latest.get("GPS_GLOBAL_ORIGIN")
        return None if o is None else (o.latitude * 1e-7, o.longitude * 1e-7, o.altitude * 1e-3)

    def request_origin(self, set_to=None, timeout: float = 30.0, every: float | None = None):
        """The vehicle's EKF origin [deg, deg, m], asked every ``every`` wall seconds
        (MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN) until one comes or ``timeout``.

        With ``set_to`` (lat, lon, alt), each attempt first sends SET_GPS_GLOBAL_ORIGIN: a
        vehicle without GPS takes it (and echoes it); a GPS-equipped ArduCopter refuses it in
        silence (EKF3 keeps the origin its GPS set) and answers the request with its own.
        Raises CommandTimeout when none came."""
        every = self.timeout if every is None else every
        msgs = []
        if set_to is not None:
            lat, lon, alt = set_to
            msgs.append(
                M.MAVLink_set_gps_global_origin_message(
                    self.sysid, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1e3))
                )
            )
        msgs.append(
            M.MAVLink_command_long_message(
                self.sysid, self.compid, M.MAV_CMD_REQUEST_MESSAGE, 0,
                M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, 0, 0, 0, 0, 0, 0,
            )
        )  # fmt: skip
        clock = self.clock
        end = clock.now() + clock.from_wall(timeout)
        while True:
            with self._cond:
                mark = self._seq
            for m in msgs:
                self.send(m)
            left = min(clock.from_wall(every), end - clock.now())
            if self.wait(
                lambda h, mark=mark: h._seq > mark and h._origin_since(mark), max(left, 0.0)
            ):
                return self.origin()
            if clock.now() >= end:
                raise CommandTimeout(f"vehicle {self.sysid}: no GPS_GLOBAL_ORIGIN")

    def _origin_since(self, mark: int) -> bool:
        # GPS_GLOBAL_ORIGIN delivered after ``mark`` (deliveries count up in self._seq)
        return self._origin_seq > mark

    def _param_answer(self, name: str, done) -> bool:
        if name in self.param_errors:
            raise ParamRefused(self.sysid, name, self.param_errors[name])
        return done(self)

    def param(self, name: str, timeout: float | None = None, retries: int | None = None) -> float:
        """Read parameter ``name`` (PARAM_REQUEST_READ, waiting for its PARAM_VALUE), decoded
        with the vehicle's encoding. Raises ParamRefused on a PARAM_ERROR."""
        self.params.pop(name, None)
        self.param_errors.pop(name, None)
        msg = M.MAVLink_param_request_read_message(self.sysid, self.compid, name.encode(), -1)
        self._request(
            msg,
            lambda h: h._param_answer(name, lambda h: name in h.params),
            timeout,
            retries,
            f"PARAM_VALUE {name}",
        )
        return self.params[name]

    def set_param(
        self,
        name: str,
        value: float,
        param_type: int | None = None,
        timeout: float | None = None,
        retries: int | None = None,
    ) -> float:
        """PARAM_SET until the vehicle echoes ``value``; returns the echoed value.

        The type sent is the one the vehicle reported for ``name`` (read first when not yet
        known; vehicles such as PX4 or MAVSDK refuse a PARAM_SET of another type), and the
        value is encoded as the vehicle encodes integers. Raises ParamRefused on a PARAM_ERROR.
        """
        if param_type is None:
            if name not in self.param_types:
                self.param(name, timeout, retries)
            param_type = self.param_types[name]
        want = param_codec.stored(value, param_type)
        self.params.pop(name, None)
        self.param_errors.pop(name, None)
        msg = M.MAVLink_param_set_message(
            self.sysid,
            self.compid,
            name.encode(),
            param_codec.encode(value, param_type, self.param_encoding),
            param_type,
        )
        self._request(
            msg,
            lambda h: h._param_answer(
                name, lambda h: abs(h.params.get(name, float("nan")) - want) <= 1e-6 * abs(want)
            ),
            timeout,
            retries,
            f"PARAM_VALUE {name}={value}",
        )
        return self.params[name]

    def set_position_target(
        self, q_ned, v_ned=None, yaw: float | None = None, time_boot_ms: int = 0
    ) -> None:
        """Stream one SET_POSITION_TARGET_LOCAL_NED (no ACK in MAVLink; send at a rate).

        Parameters
        ----------
        q_ned : (3,) [m] local NED position
        v_ned : (3,) [m/s] or None, velocity feed-forward
        yaw : float [rad] NED heading, or None to leave it
        """
        mask = (
            M.POSITION_TARGET_TYPEMASK_AX_IGNORE
            | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
            | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
            | M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        )
        if v_ned is None:
            mask |= (
                M.POSITION_TARGET_TYPEMASK_VX_IGNORE
                | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
            )
            v_ned = (0.0, 0.0, 0.0)
        if yaw is None:
            mask |= M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
            yaw = 0.0
        self.send(
            M.MAVLink_set_position_target_local_ned_message(
                time_boot_ms,
                self.sysid,
                self.compid,
                M.MAV_FRAME_LOCAL_NED,
                mask,
                *map(float, q_ned),
                *map(float, v_ned),
                0.0,
                0.0,
                0.0,
                float(yaw),
                0.0,
            )
        )

    def setup_signing(self, key: signing.SecretKey, initial_timestamp: int | None = None) -> None:
        """Give the vehicle the fleet key (SETUP_SIGNING; no reply exists, so no ACK).

        Send it over a link you trust, while the vehicle is disarmed, then call
        ``link.enable_signing(key)``.
        """
        self.send(signing.setup_signing_message(self.sysid, key, initial_timestamp))
