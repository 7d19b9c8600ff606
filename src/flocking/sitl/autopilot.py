"""ArduCopter's GUIDED-flight semantics for one simulated vehicle, without any I/O.

:class:`CopterAutopilot` answers MAVLink messages, decides which telemetry is due, and turns its
current target into a local-NED setpoint for the plant. Everything is in simulated time
(``now``, [s]). The facts it reproduces are ArduCopter 4.x's; each job is in its own module,
and this class only ties them together (the vehicle's identity and observed state, the lock,
the message dispatch, the plant's observation):

- :mod:`~flocking.sitl.flight_modes`: modes, arming, takeoff;
- :mod:`~flocking.sitl.commands`: COMMAND_LONG / COMMAND_INT and their COMMAND_ACK;
- :mod:`~flocking.sitl.guided_targets`: SET_POSITION_TARGET_LOCAL_NED in GUIDED;
- :mod:`~flocking.sitl.commanded_state`: the setpoint each period (hold, targets, takeoff, LAND,
  RTL), shaped by :mod:`~flocking.sitl.target_shaping`;
- :mod:`~flocking.sitl.position_estimate`: the EKF origin, external navigation, the estimate;
- :mod:`~flocking.sitl.failsafes`: the GCS and EKF failsafes;
- :mod:`~flocking.sitl.land_detector`: touchdown, land complete, auto-disarm;
- :mod:`~flocking.sitl.param_service`: the parameter protocol, boot-only parameters;
- :mod:`~flocking.sitl.telemetry_messages`: the messages it sends (and its WSN ranges);
- :mod:`~flocking.sitl.message_rates`: message intervals, data streams, what is due when.

The names this module had before the split (the mode numbers, the limits, :func:`shape_towards`)
still import from here.
"""

from __future__ import annotations

import threading

import numpy as np

from flocking.base.moved import renamed
from flocking.mavlink.mav import mavlink
from flocking.sitl.commanded_state import CommandedState
from flocking.sitl.commands import Commands
from flocking.sitl.failsafes import EKF_FAILSAFE_TIME, Failsafes
from flocking.sitl.flight_modes import (
    ARMABLE_MODES,
    BRAKE,
    GUIDED,
    LAND,
    LOITER,
    NEEDS_POSITION,
    RTL,
    STABILIZE,
    SUPPORTED_MODES,
    FlightModes,
)
from flocking.sitl.guided_targets import GuidedTargets
from flocking.sitl.land_detector import LAND_DETECT_TIME, LANDED_ALT, LANDED_VZ, LandDetector
from flocking.sitl.message_rates import MessageRates
from flocking.sitl.param_service import ParamService
from flocking.sitl.param_store import ParamStore
from flocking.sitl.position_estimate import EARTH_RADIUS, EXTNAV_TIMEOUT, PositionEstimate
from flocking.sitl.target_shaping import shape_towards
from flocking.sitl.telemetry_messages import TelemetryMessages

M = mavlink

#: the parts of :class:`CopterAutopilot`, one job each (no two define the same name)
JOBS = (
    FlightModes,
    Commands,
    GuidedTargets,
    CommandedState,
    PositionEstimate,
    Failsafes,
    LandDetector,
    ParamService,
    TelemetryMessages,
    MessageRates,
)


class CopterAutopilot(*JOBS):
    """One simulated ArduCopter's flight logic (thread-safe; all times simulated).

    Parameters
    ----------
    sysid : int
        MAVLink system id (also SYSID_THISMAV).
    params : ParamStore or None
        Parameters; ArduCopter defaults when None.
    home_ned : (3,) array_like, [m]
        Where the vehicle stands, in its local NED frame (ground level).
    origin : (lat_deg, lon_deg, alt_m) or None
        A configured EKF origin (as with GPS); indoors None until SET_GPS_GLOBAL_ORIGIN.
    yaw_ned : float, [rad]
        Its heading on the ground, NED.

    Attributes
    ----------
    q, v : (3,) ndarray, NED [m], [m/s]
        Where the vehicle believes it is (its EKF estimate) and its velocity.
    q_true : (3,) ndarray, NED [m]
        Where the plant really is.
    cmd_q : (3,) ndarray, NED [m]
        The commanded position (:mod:`~flocking.sitl.commanded_state`).
    p, p_true, cmd_p, extnav_p
        The old names of ``q``, ``q_true``, ``cmd_q``, ``extnav_q`` (``p`` is velocity in
        the engine); they work, with a ``DeprecationWarning``, until 0.3.
    """

    p = renamed("q")
    p_true = renamed("q_true")
    cmd_p = renamed("cmd_q")
    extnav_p = renamed("extnav_q")

    def __init__(
        self,
        sysid: int,
        params: ParamStore | None = None,
        home_ned=(0, 0, 0),
        origin: tuple[float, float, float] | None = None,
        yaw_ned: float = 0.0,
    ):
        self.sysid = sysid
        self.compid = M.MAV_COMP_ID_AUTOPILOT1
        self.params = params or ParamStore.defaults()
        self.params.set("SYSID_THISMAV", sysid)
        self.lock = threading.RLock()
        self.ground_d = float(home_ned[2])
        self.home = np.asarray(home_ned, dtype=float).copy()
        # the latest observation (NED) from the physics thread
        self.q = self.home.copy()
        self.v = np.zeros(3)
        self.euler = np.array([0.0, 0.0, yaw_ned])
        self.rates = np.zeros(3)
        self.q_true = self.q.copy()  # where the plant really is; self.q is the estimate
        self.pending: list = []  # messages to send at the next telemetry call
        self.events: list[tuple[float, str]] = []
        self._now = 0.0
        self._init_param_service()
        self._init_flight_modes()
        self._init_position_estimate(origin)
        self._init_commanded_state(yaw_ned)
        self._init_guided_targets()
        self._init_failsafes()
        self._init_land_detector()
        self._init_message_rates()
        self._init_telemetry_messages()

    def _event(self, now: float, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        self.events.append((now, text))
        self.pending.append(M.MAVLink_statustext_message(severity, text.encode()[:50]))

    def handle(self, msg, now: float) -> list:
        """Answer one incoming message; returns the replies to send (possibly none)."""
        with self.lock:
            self._now = now
            kind = msg.get_type()
            handler = getattr(self, "_on_" + kind.lower(), None)
            if handler is None:
                return []
            out = handler(msg, now) or []
            out.extend(self.pending)
            self.pending.clear()
            return out

    def observe(self, now: float, q_ned, v_ned, euler_ned, rates) -> None:
        """Take the plant's latest state (NED) and run failsafes, timeouts and touchdown."""
        with self.lock:
            self._now = now
            self.q_true = np.asarray(q_ned, dtype=float)
            self.v = np.asarray(v_ned, dtype=float)
            self._estimate_position(now)
            self.euler = np.asarray(euler_ned, dtype=float)
            self.rates = np.asarray(rates, dtype=float)
            self._failsafe_gcs(now)
            self._failsafe_ekf(now)
            self._detect_landing(now)


__all__ = [
    "ARMABLE_MODES",
    "BRAKE",
    "EARTH_RADIUS",
    "EKF_FAILSAFE_TIME",
    "EXTNAV_TIMEOUT",
    "GUIDED",
    "JOBS",
    "LAND",
    "LAND_DETECT_TIME",
    "LANDED_ALT",
    "LANDED_VZ",
    "LOITER",
    "NEEDS_POSITION",
    "RTL",
    "STABILIZE",
    "SUPPORTED_MODES",
    "CopterAutopilot",
    "M",
    "shape_towards",
]
