"""Checks before the station arms anything. Each refusal is one :class:`PreflightError` line.

Refused: a vehicle whose GCS failsafe is off (FS_GCS_ENABLE 0, ArduCopter's default: it would
fly on with a dead link), whose SYSID_MYGCS is not this station (its failsafe would never be
reset by our heartbeats, nor honour them), two vehicles with one system id (on two links, or
on one shared link: their sequence numbers interleave), a vehicle without a position once the
EKF origin is sent, and a radio budget above a link's rate.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass

from flocking.errors import UsageError, warn
from flocking.gcs.budget import DOWNLINK_DEFAULT, RadioBudget, radio_budget
from flocking.gcs.mav import mavlink
from flocking.gcs.vehicle_handle import (
    CommandRefused,
    CommandTimeout,
    ParamRefused,
    VehicleHandle,
)

M = mavlink
#: sequence numbers going back this often in the listening window: two vehicles, one id
SEQ_BACKWARDS_LIMIT = 3


class PreflightError(UsageError):
    """A vehicle or link the station refuses to fly (one line)."""

    def __init__(self, problem: str) -> None:
        super().__init__("preflight", problem)


@dataclass(frozen=True)
class LinkBudget:
    url: str
    vehicles: int
    budget: RadioBudget


def mission_duplicates(sysids: list[int]) -> list[int]:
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
    groups: dict[str, int] = defaultdict(int)
    for v in mission.vehicles:
        groups[v.url] += 1
    return [
        LinkBudget(
            url,
            k,
            radio_budget(k, {"SET_POSITION_TARGET_LOCAL_NED": st.setpoint_hz}, down, signed=signed),
        )
        for url, k in groups.items()
    ]


def check_budget(mission, signed: bool) -> list[LinkBudget]:
    out = budgets(mission, signed)
    for b in out:
        if b.budget.total > mission.station.link_rate:
            raise PreflightError(
                f"radio budget {b.budget.total:.0f} B/s for {b.vehicles} vehicles on {b.url} "
                f"exceeds station.link_rate {mission.station.link_rate:.0f} B/s (lower "
                "station.setpoint_hz or telemetry_hz, or give vehicles their own links)"
            )
    return out


def check_ids(station, handles: dict[int, VehicleHandle], listen: float) -> None:
    """Refuse system ids heard on two links, or from two senders on one link."""
    marks = {s: h.seq_backwards for s, h in handles.items()}
    time.sleep(listen)  # every link has been heard for a while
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
    for name, value in st.set_params.items():
        try:
            h.set_param(name, value)
        except CommandTimeout:
            raise PreflightError(f"vehicle {h.sysid}: could not set {name} = {value:g}") from None
        except ParamRefused as exc:
            raise PreflightError(f"{exc} (setting it to {value:g})") from None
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


def set_origin_and_check_position(h: VehicleHandle, mission, timeout: float) -> None:
    """Send the EKF origin (indoors there is no GPS), then wait for a fresh position."""
    lat, lon, alt = mission.station.origin
    try:
        h.set_origin(lat, lon, alt)
    except CommandTimeout:
        raise PreflightError(f"vehicle {h.sysid}: the EKF origin was not accepted") from None
    since = time.monotonic()
    if not h.wait(lambda h: h.heard_at.get("LOCAL_POSITION_NED", 0.0) > since, timeout):
        raise PreflightError(
            f"vehicle {h.sysid}: no position (no LOCAL_POSITION_NED after the EKF origin)"
        )


def set_rates(h: VehicleHandle, hz: float) -> None:
    for mid in (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_ATTITUDE):
        try:
            h.set_message_interval(mid, hz)
        except (CommandRefused, CommandTimeout) as exc:
            warn(f"vehicle {h.sysid}: message {mid} at {hz:g} Hz not set: {exc}")
