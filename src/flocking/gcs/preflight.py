"""Checks before the station arms anything. Each refusal is one :class:`PreflightError` line.

Refused: a vehicle whose GCS failsafe is off (FS_GCS_ENABLE 0, ArduCopter's default: it would
fly on with a dead link), whose SYSID_MYGCS is not this station (its failsafe would never be
reset by our heartbeats, nor honour them), two vehicles with one system id (on two links, or
on one shared link: their sequence numbers interleave), a vehicle without a position once the
EKF origin is sent, and a radio budget above a link's rate. With ``localization.enabled``: a
vehicle not set up for external navigation (EK3_SRC1_POSXY and EK3_SRC1_POSZ 6, which
``station.set_params`` may set, as ArduPilot switches EKF sources live; VISO_TYPE 1, which it
may not: ArduPilot reads it at boot), one whose ranges do not come, or come for another
layout, and one without a WSN estimate. Written and read back: every vehicle's GUID_TIMEOUT
(``station.guid_timeout``, :func:`guided_timeout`), how long it flies on its last target
when the station's stream stops (a gap, or a lost vehicle's flight before it brakes).
"""

from __future__ import annotations

import contextlib
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from flocking.base.errors import UsageError, warn
from flocking.gcs.budget import DOWNLINK_DEFAULT, RadioBudget, radio_budget
from flocking.gcs.mission_file import REBOOT_REQUIRED
from flocking.gcs.vehicle_handle import (
    CommandRefused,
    CommandTimeout,
    ParamRefused,
    VehicleHandle,
)
from flocking.localization import builtin_layout, crlb_rmse
from flocking.mavlink import video, wsn_ranges
from flocking.mavlink.mav import mavlink

M = mavlink
#: sequence numbers going back this often in the listening window: two vehicles, one id
SEQ_BACKWARDS_LIMIT = 3


class PreflightError(UsageError):
    """A vehicle or link the station refuses to fly (one line)."""

    def __init__(self, problem: str) -> None:
        super().__init__("preflight", problem)


@dataclass(frozen=True)
class LinkBudget:
    """The radio budget of one link.

    Attributes
    ----------
    url : str
        The link, as pymavlink spells it.
    vehicles : int
        The vehicles sharing it.
    budget : RadioBudget
        Its bytes per second at the mission's rates.
    """

    url: str
    vehicles: int
    budget: RadioBudget


def mission_duplicates(sysids: list[int]) -> list[int]:
    """The system ids given more than once in ``sysids``, sorted."""
    seen: dict[int, int] = defaultdict(int)
    for s in sysids:
        seen[s] += 1
    return sorted(s for s, k in seen.items() if k > 1)


def budgets(mission, signed: bool) -> list[LinkBudget]:
    """The radio budget of every link (vehicles grouped by URL) at the mission's rates."""
    st = mission.station
    down = dict(DOWNLINK_DEFAULT)
    down["LOCAL_POSITION_NED"] = max(st.telemetry_hz, down.get("LOCAL_POSITION_NED", 0.0))
    down["ATTITUDE"] = max(st.telemetry_hz, down.get("ATTITUDE", 0.0))
    up = {"SET_POSITION_TARGET_LOCAL_NED": st.setpoint_hz}
    sizes = {}
    loc = mission.scenario.localization
    if loc.enabled:  # the fixes up, and the ranges the vehicles relay (wsn_ranges) down
        up["VISION_POSITION_ESTIMATE"] = loc.rate
        down["DEBUG_FLOAT_ARRAY"] = loc.rate
        nodes = len(builtin_layout(loc.layout).nodes)
        sizes["DEBUG_FLOAT_ARRAY"] = wsn_ranges.message_size(nodes, signed)
    groups: dict[str, int] = defaultdict(int)
    for v in mission.vehicles:
        groups[v.url] += 1
    return [
        LinkBudget(url, k, radio_budget(k, up, down, signed=signed, sizes=sizes))
        for url, k in groups.items()
    ]


def video_budgets(mission) -> list[LinkBudget]:
    """With ``[perception] camera = "on"``: each vehicle's video link, named ``video
    HOST:PORT``, at the camera's byte rate (:func:`flocking.mavlink.video.byte_rate`; all
    downlink)."""
    pt = mission.scenario.perception
    if pt.camera != "on":
        return []
    s = pt.spec
    rate = video.byte_rate(s.width, s.height, s.fps)
    return [
        LinkBudget(f"video {v.video}", 1, RadioBudget(1, 0.0, rate, {"video frames": rate}))
        for v in mission.vehicles
    ]


def check_budget(mission, signed: bool) -> list[LinkBudget]:
    """The radio budget of every link; refuse one above ``station.link_rate``, and a video
    link (:func:`video_budgets`) above ``station.video_link_rate``.

    Raises
    ------
    PreflightError
        Naming the link, its budget and what to lower.
    """
    out = budgets(mission, signed)
    for b in out:
        if b.budget.total > mission.station.link_rate:
            raise PreflightError(
                f"radio budget {b.budget.total:.0f} B/s for {b.vehicles} vehicles on {b.url} "
                f"exceeds station.link_rate {mission.station.link_rate:.0f} B/s (lower "
                "station.setpoint_hz or telemetry_hz, or give vehicles their own links)"
            )
    for b in video_budgets(mission):
        top = mission.station.video_link_rate
        if b.budget.total > top:
            s = mission.scenario.perception.spec
            raise PreflightError(
                f"{b.url}: {b.budget.total:.0f} B/s ({s.width} x {s.height} at {s.fps:g} fps) "
                f"exceeds station.video_link_rate {top:.0f} B/s (lower perception.width, "
                "height or fps)"
            )
        out.append(b)
    return out


def check_own_links(mission) -> None:
    """Localization on: refuse vehicles sharing a link. VISION_POSITION_ESTIMATE has no
    target system, so on a shared link (one UDP port, one broadcast radio) every vehicle
    would fuse every vehicle's fixes."""
    if not mission.scenario.localization.enabled:
        return
    groups: dict[str, list[int]] = defaultdict(list)
    for v in mission.vehicles:
        groups[v.url].append(v.sysid)
    for url, ids in groups.items():
        if len(ids) > 1:
            raise PreflightError(
                f"localization.enabled: vehicles {ids} share {url}, and VISION_POSITION_ESTIMATE "
                "has no target system (each would fly on the others' fixes); give every "
                "vehicle its own link"
            )


def check_ids(station, handles: dict[int, VehicleHandle], listen: float) -> None:
    """Refuse system ids heard on two links, or from two senders on one link, after
    listening ``listen`` [s] mission time."""
    marks = {s: h.seq_backwards for s, h in handles.items()}
    station.clock.sleep_until(station.clock.now() + listen)  # every link heard for a while
    dup = station.duplicates()
    if dup:
        raise PreflightError(f"duplicate system ids {dup}: heard on more than one link")
    twice = sorted(
        s for s, h in handles.items() if h.seq_backwards - marks[s] >= SEQ_BACKWARDS_LIMIT
    )
    if twice:
        raise PreflightError(
            f"duplicate system ids {twice}: two vehicles answer to each (interleaved "
            "sequence numbers on one link); give every vehicle its own SYSID_THISMAV"
        )


def _param(h: VehicleHandle, name: str) -> float:
    try:
        return h.param(name)
    except CommandTimeout:
        raise PreflightError(f"vehicle {h.sysid}: no answer for parameter {name}") from None
    except ParamRefused as exc:
        raise PreflightError(str(exc)) from None


def check_vehicle(h: VehicleHandle, mission) -> None:
    """Parameters first (written as the mission says, then read back), then the failsafe."""
    st = mission.station
    boot_only = sorted(REBOOT_REQUIRED & set(st.set_params))  # (a mission file refuses them)
    if boot_only:
        raise PreflightError(
            f"station.set_params.{boot_only[0]}: it takes effect only at boot; set it on "
            f"vehicle {h.sysid} and reboot it"
        )
    for name, value in st.set_params.items():
        try:
            h.set_param(name, value)
        except CommandTimeout:
            raise PreflightError(f"vehicle {h.sysid}: could not set {name} = {value:g}") from None
        except ParamRefused as exc:
            raise PreflightError(f"{exc} (setting it to {value:g})") from None
    try:
        h.set_param("GUID_TIMEOUT", st.guid_timeout)
    except CommandTimeout:
        raise PreflightError(f"vehicle {h.sysid}: could not set GUID_TIMEOUT") from None
    except ParamRefused as exc:
        raise PreflightError(f"{exc} (station.guid_timeout = {st.guid_timeout:g})") from None
    if h.armed:
        raise PreflightError(f"vehicle {h.sysid} is armed already; land and disarm it first")
    fs = _param(h, "FS_GCS_ENABLE")
    if int(fs) == 0:
        raise PreflightError(
            f"vehicle {h.sysid}: FS_GCS_ENABLE is 0 (ArduCopter's default): it would keep "
            "flying on a dead link; set it to 5 (land) on the vehicle or in station.set_params"
        )
    mygcs = _param(h, "SYSID_MYGCS")
    if int(mygcs) != st.sysid:
        raise PreflightError(
            f"vehicle {h.sysid}: SYSID_MYGCS is {int(mygcs)}, not this station ({st.sysid}): "
            "its GCS failsafe would not hear our heartbeats"
        )


def guided_timeout(h: VehicleHandle, want: float | None = None) -> float:
    """The vehicle's GUID_TIMEOUT [s], read back: how long it flies on its last target once
    the station is silent (a lost vehicle's sphere covers that much travel).

    ``want`` [s]: the value preflight wrote (``station.guid_timeout``); a vehicle that reads
    back another (beyond REAL32's rounding) is refused."""
    value = _param(h, "GUID_TIMEOUT")
    if not (np.isfinite(value) and value >= 0):
        raise PreflightError(f"vehicle {h.sysid}: GUID_TIMEOUT is {value:g}, not a duration")
    if want is not None and abs(value - want) > 1e-6 * max(1.0, want):
        raise PreflightError(
            f"vehicle {h.sysid}: GUID_TIMEOUT reads {value:g} after the station wrote "
            f"{want:g} (station.guid_timeout); it would fly on that long through a gap"
        )
    return float(value)


def establish_origin(h: VehicleHandle, mission, timeout: float) -> tuple[float, float, float]:
    """The vehicle's EKF origin [deg, deg, m]: the mission's ``station.origin`` when the
    vehicle takes it (indoors: no GPS), else the one it set itself (a GPS-equipped ArduCopter
    sets its own about 20 s after boot and refuses another), waited for up to ``timeout``
    wall seconds."""
    origin = mission.station.origin
    try:
        return h.request_origin(origin, timeout)
    except CommandTimeout:
        if origin is None:
            raise PreflightError(
                f"vehicle {h.sysid}: no EKF origin after {timeout:g} s (no GPS fix yet? "
                "indoors, without GPS, give station.origin)"
            ) from None
        raise PreflightError(
            f"vehicle {h.sysid}: the EKF origin was not accepted, and it reports none of its own"
        ) from None


def confirm_origin(h: VehicleHandle, mission, timeout: float) -> tuple[float, float, float] | None:
    """The vehicle's EKF origin once more, now that it has a position (:func:`establish_origin`
    again: ``station.origin`` sent again, then asked for). ArduCopter's EKF3 takes an origin
    sent in the moment before its filter starts (a vehicle without GPS booted seconds before
    the station), echoes it, and drops it when the filter starts: it then answers no request
    for it, has no global position (GLOBAL_POSITION_INT lat = lon = 0) and never a home. Sent
    again once the filter runs, it is kept; one still held is answered at once. Only an
    ArduPilot vehicle (its heartbeat's autopilot) is asked: other autopilots keep the
    :func:`establish_origin` one (MAVSDK's server echoes an origin only when it changes).

    Returns
    -------
    (lat, lon, alt) : [deg, deg, m], or ``None`` for another autopilot

    Raises
    ------
    PreflightError
        When no origin comes within ``timeout`` wall seconds.
    """
    hb = h.heartbeat
    if hb is None or hb.autopilot != M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return None
    origin = mission.station.origin
    try:
        return h.request_origin(origin, timeout)
    except CommandTimeout:
        raise PreflightError(
            f"vehicle {h.sysid}: its EKF origin was lost once its EKF started"
            + (", and it takes station.origin no more" if origin is not None else "")
        ) from None


def check_shared_origin(mission, origins) -> None:
    """Localization on: every vehicle must fly in the station's frame (its EKF origin the
    mission's ``station.origin``), as the WSN fixes are sent in that one frame."""
    if not mission.scenario.localization.enabled:
        return
    want = mission.station.origin
    if want is None:
        raise PreflightError(
            "localization.enabled needs station.origin (the WSN fixes are sent in its frame)"
        )
    for v, o in zip(mission.vehicles, origins, strict=True):
        if abs(o[0] - want[0]) > 2e-7 or abs(o[1] - want[1]) > 2e-7:
            raise PreflightError(
                f"vehicle {v.sysid}: its EKF origin ({o[0]:.7f}, {o[1]:.7f}) is its own, not "
                "station.origin (a GPS set it?): with localization.enabled turn the GPS off "
                "(GPS1_TYPE 0) so that it takes the station's"
            )


def check_position(h: VehicleHandle, timeout: float) -> None:
    """Wait for a fresh LOCAL_POSITION_NED (ArduCopter sends it once its EKF has a position,
    at the rate :func:`set_rates` asked)."""
    since = h.clock.now()
    if not h.wait(lambda h: h.heard_at.get("LOCAL_POSITION_NED", -float("inf")) > since, timeout):
        raise PreflightError(
            f"vehicle {h.sysid}: no position (no LOCAL_POSITION_NED after the EKF origin)"
        )


def set_origin_and_check_position(h: VehicleHandle, mission, timeout: float) -> None:
    """:func:`establish_origin`, :func:`set_rates` (ArduCopter streams nothing it was not
    asked for), :func:`check_position`, then :func:`confirm_origin`."""
    establish_origin(h, mission, timeout)
    set_rates(h, mission.station.telemetry_hz)
    check_position(h, timeout)
    confirm_origin(h, mission, timeout)


#: ArduPilot's STATUSTEXT prefix for a failed pre-arm check
PREARM_PREFIX = ("PreArm:",)
PREARM_ASK_WAIT = 2.0  # [s] wall: the texts MAV_CMD_RUN_PREARM_CHECKS makes


def check_ready_to_arm(h: VehicleHandle, hz: float, timeout: float) -> None:
    """Wait up to ``timeout`` wall seconds for the vehicle's pre-arm checks to pass (SYS_STATUS
    health bit MAV_SYS_STATUS_PREARM_CHECK, which ArduPilot reports); refuse it with its own
    reason otherwise (MAV_CMD_RUN_PREARM_CHECKS makes ArduPilot say why, as "PreArm: ...").
    A vehicle that does not report the bit is not checked here (arming will tell)."""
    try:
        h.set_message_interval(M.MAVLINK_MSG_ID_SYS_STATUS, hz, retries=0)
    except (CommandRefused, CommandTimeout):
        return
    wall = h.clock.from_wall  # the waits here are a real vehicle's, in wall seconds
    if not h.wait(lambda h: "SYS_STATUS" in h.latest, wall(2.0 * h.timeout)):
        return
    if h.prearm_passing is None:
        return
    healthy = h.wait(lambda h: h.prearm_passing, wall(timeout))
    if healthy:
        return
    asked = h.clock.now()
    with contextlib.suppress(CommandTimeout):
        h.command(M.MAV_CMD_RUN_PREARM_CHECKS, retries=0, check=False)
    h.wait(lambda h: h.text_since(asked, PREARM_PREFIX) is not None, wall(PREARM_ASK_WAIT))
    why = h.text_since(asked, PREARM_PREFIX) or h.text_since(0.0, PREARM_PREFIX)
    raise PreflightError(
        f"vehicle {h.sysid} is not ready to arm after {timeout:g} s: "
        + (why or "its pre-arm checks fail (SYS_STATUS) and it gave no reason")
    )


def check_home(h: VehicleHandle, timeout: float) -> None:
    """Wait up to ``timeout`` wall seconds for the vehicle's home (HOME_POSITION, asked for
    each second): ArduCopter refuses to arm while "AHRS: waiting for home", which its pre-arm
    bit does not cover (indoors its home comes a moment after its first position). Only an
    ArduPilot vehicle (its heartbeat's autopilot) is checked: one that cannot be asked (no
    answer, or UNSUPPORTED) is not, nor are other autopilots (MAVSDK's server accepts the
    request and sends nothing, as ArduPilot does before it has a home)."""
    hb = h.heartbeat
    if hb is None or hb.autopilot != M.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return
    clock = h.clock
    end = clock.now() + clock.from_wall(timeout)
    while True:
        asked = clock.now()
        try:
            res = h.command(
                M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION, retries=0, check=False
            )
        except CommandTimeout:
            return
        if res.result == M.MAV_RESULT_UNSUPPORTED:
            return
        got = h.wait(
            # at or after the request: in lockstep the answer may come at the same instant
            lambda h, asked=asked: h.heard_at.get("HOME_POSITION", -float("inf")) >= asked,
            clock.from_wall(h.timeout),
        )
        if got:
            return
        if clock.now() > end:
            why = h.text_since(0.0, ("PreArm:", "Arm:"))
            raise PreflightError(
                f"vehicle {h.sysid} has no home position after {timeout:g} s"
                + (f": {why}" if why else "")
            )


def set_rates(h: VehicleHandle, hz: float) -> None:
    """Ask vehicle ``h`` for LOCAL_POSITION_NED and ATTITUDE at ``hz`` [Hz]; warn if refused."""
    for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE):
        try:
            h.set_message_interval(mid, hz)
        except (CommandRefused, CommandTimeout) as exc:
            warn(f"vehicle {h.sysid}: message {mid} at {hz:g} Hz not set: {exc}")


#: what ArduCopter needs to fly on VISION_POSITION_ESTIMATE: name -> (value, why); the EKF
#: sources switch live (station.set_params may set them), VISO_TYPE only at boot
EXTNAV_PARAMS = {
    "EK3_SRC1_POSXY": (6, "horizontal position from external navigation"),
    "EK3_SRC1_POSZ": (6, "height from external navigation, the frame the station flies in"),
}
VISO_TYPE_MAVLINK = 1  # AP_VisualOdom's MAVLink backend; 0 (the default) drops the fixes


def check_external_navigation(h: VehicleHandle, i: int, nav, timeout: float) -> None:
    """Localization on: vehicle ``h`` (``i`` in the mission's order) flies on the station's
    WSN estimates. Its parameters, then its ranges at the mission's rate, then an estimate
    (within ``timeout`` [s] mission time)."""
    viso = _param(h, "VISO_TYPE")
    if int(viso) != VISO_TYPE_MAVLINK:
        raise PreflightError(
            f"vehicle {h.sysid}: VISO_TYPE is {int(viso)}: set it to {VISO_TYPE_MAVLINK} on the "
            "vehicle and reboot it (it takes effect at boot)"
        )
    for name, (value, why) in EXTNAV_PARAMS.items():
        got = _param(h, name)
        if int(got) != value:
            raise PreflightError(
                f"vehicle {h.sysid}: {name} is {int(got)}, not {value} ({why}); set it on the "
                f"vehicle or in station.set_params"
            )
    try:
        nav.source.start(i, nav.rate)
    except CommandRefused:
        raise PreflightError(
            f"vehicle {h.sysid} sends no WSN ranges (DEBUG_FLOAT_ARRAY refused; a simulated "
            "vehicle needs flocking sitl --wsn LAYOUT)"
        ) from None
    except CommandTimeout:
        raise PreflightError(f"vehicle {h.sysid}: no answer for the WSN range rate") from None
    clock = nav.clock
    clock.wait_for(lambda: nav.has_estimate(i) or i in nav.wrong_count, clock.now() + timeout)
    if nav.has_estimate(i):
        return
    if i in nav.wrong_count:
        raise PreflightError(
            f"vehicle {h.sysid}: ranges to {nav.wrong_count[i]} WSN nodes, the mission's "
            f"layout {nav.layout.name} has {len(nav.layout.nodes)}"
        )
    raise PreflightError(
        f"vehicle {h.sysid}: no WSN position estimate (no usable ranges) after {timeout:g} s"
    )


def warn_tolerance(mission, slots, layout) -> None:
    """Localization on: warn when ``simulation.tolerance`` is below twice the estimates'
    predicted RMSE at the slots (the Cramer-Rao bound): the mission sees the formation
    through the estimates, and might never see it held."""
    if not mission.scenario.localization.enabled:
        return
    predicted = float(np.sqrt(np.mean(crlb_rmse(layout.anchors, slots, layout.sigmas) ** 2)))
    tol = mission.scenario.simulation.tolerance
    if tol < 2.0 * predicted:
        warn(
            f"{mission.source}: simulation.tolerance {tol:g} m is below twice the WSN "
            f"estimates' predicted RMSE at the slots ({predicted:.3f} m): the mission may "
            "never see the formation held"
        )
