"""The ground station of a formation mission: connect, check, fly
:func:`flocking.formation.mission.fly_formation` on a :class:`MavlinkFleet`, land, and write a
run folder comparable with a simulated formation run (plus the flight's .tlog).
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from flocking.base.clock import Clock, WallClock, run_parallel
from flocking.base.errors import ThreadFault, Unavailable, warn
from flocking.base.faults import Faults
from flocking.base.outdir import check_not_busy, check_out_dir, writing_folder
from flocking.base.vehicle_clock import VehicleClock
from flocking.formation.fleet import FleetError
from flocking.formation.metrics import (
    flight_metrics,
    formation_rms_series,
    vehicle_obstacle_counts,
)
from flocking.formation.mission import MissionLog, MissionPlan, fly_formation, make_guidance
from flocking.formation.run import FormationResult
from flocking.formation.scenario_plan import mission_plan
from flocking.gcs import preflight, station_video
from flocking.gcs.link import Link, StationLinks
from flocking.gcs.mavlink_fleet import MavlinkFleet
from flocking.gcs.mission_file import GcsMission
from flocking.gcs.range_source import MavlinkRangeSource
from flocking.gcs.status import StatusPrinter
from flocking.gcs.wsn_nav import WsnNavigator
from flocking.localization import builtin_layout
from flocking.mavlink import signing
from flocking.mavlink.frames import RoomFrame, room_frames
from flocking.mavlink.signing import SecretKey
from flocking.mavlink.tlog import TlogWriter
from flocking.model.trajectory import Trajectory
from flocking.quad.params import preset
from flocking.runs.io import write_marker

TLOG = "flight.tlog"
FAULT = "fault.json"  # what a station thread's fault was and what the station did about it
MISSION_THREAD = "station mission"  # the thread that flies the mission (fly_mission's caller)
ID_LISTEN = 0.5  # [s] wall: listening for two senders with one system id
SIGNED_HEARTBEAT_WAIT = (5.0, 1.0)  # [s] mission (5 heartbeats) + [s] wall (round trips)
POSITION_WAIT = (3.0, 2.0)  # [s] mission + [s] wall: a fresh position or WSN estimate
GUID_TIMEOUT = 3.0  # [s] ArduCopter's default (the plan's without a fleet to read it from)


@dataclass
class StationRun:
    """What a station run produced.

    Attributes
    ----------
    result : FormationResult or None
        The run folder's content (None when the flight did not reach the mission).
    station : dict
        StationLinks measurements (also in ``metrics.json`` under ``"station"``).
    fleet : MavlinkFleet
    tlog : Path
    tlog_messages : int
        Messages in the .tlog, in and out (after the links stopped).
    """

    result: FormationResult
    station: dict[str, Any]
    fleet: MavlinkFleet
    tlog: Path
    tlog_messages: int = 0


def station_plan(mission: GcsMission, lost_coast: float = GUID_TIMEOUT) -> MissionPlan:
    """The formation scenario's plan with the station's takeoff, hold and loss policy (the
    mission flies a lost vehicle's hold, ``loss_hold``; the station lands at the end itself).

    ``lost_coast`` [s]: how long a lost vehicle may fly on before it brakes (its sphere's
    cap): the largest GUID_TIMEOUT the vehicles reported in preflight."""
    st = mission.station
    n = len(mission.vehicles)
    return replace(
        mission_plan(mission.scenario),
        takeoff_altitude=np.full(n, st.takeoff_altitude),
        stop_when_held=st.hold > 0,
        hold=st.hold,
        land=False,
        on_loss=st.on_loss,
        loss_hold=st.loss_hold,
        lost_coast=float(lost_coast),
    )


def mission_clock(mission: GcsMission) -> WallClock:
    """The clock ``station.clock`` names, at ``station.time_scale``: the wall clock, or one
    that keeps pace with the vehicles' own clocks
    (:class:`~flocking.base.vehicle_clock.VehicleClock`, held at most ``lead`` = half a
    second ahead of the slowest: five of its 10 Hz reports; a vehicle silent for a second of
    mission time, a third of ``station.lost_timeout``'s default, no longer holds it)."""
    st = mission.station
    if st.clock == "vehicles":
        return VehicleClock(st.time_scale, lead=0.5, stale=1.0)
    return WallClock(st.time_scale)


def open_links(
    mission: GcsMission,
    tlog: TlogWriter,
    key: SecretKey | None,
    clock: Clock | None = None,
    faults: Faults | None = None,
) -> list[Link]:
    """One :class:`Link` per distinct URL (vehicles sharing a URL share its link), on
    ``clock`` (a wall clock at ``station.time_scale`` when None); a link's I/O thread that
    stops on an unexpected exception records it in ``faults``."""
    st = mission.station
    clock = clock if clock is not None else mission_clock(mission)
    links: dict[str, Link] = {}
    for v in mission.vehicles:
        if v.url not in links:
            try:
                link = Link(
                    v.url,
                    source_system=st.sysid,
                    source_component=st.component,
                    tlog=tlog,
                    heartbeat_period=1.0,  # [s] mission time
                    baud=v.baud,
                    clock=clock,
                    on_fault=None if faults is None else faults.record,
                )
            except BaseException:  # one URL cannot be opened: close the others
                for made in links.values():
                    made.stop()
                raise
            links[v.url] = link
    del key  # signing is switched on after discovery (see _signing)
    return list(links.values())


def _signing(mission: GcsMission, station: StationLinks, handles, key: SecretKey | None) -> None:
    """Give every vehicle the fleet key (signed, so vehicles that have it accept it too), then
    wait for each one's signed heartbeat."""
    if key is None:
        warn(
            f'{mission.source}: station.signing_key_file = "off": MAVLink signing is off, '
            "anyone on the link can command the vehicles"
        )
        return
    # the stamps start at the latest clock of this machine's and the vehicles': ArduPilot
    # takes a new signed stream only if it is at most a minute behind its own timestamp,
    # which follows its GPS time (SITL's runs at its speed-up, ahead of the wall clock)
    stamp = signing.timestamp_now()
    for h in handles.values():
        t = h.unix_time()
        if t is not None:
            stamp = max(stamp, signing.timestamp_now(t))
    for link in station.links:
        link.enable_signing(key, stamp)
    for h in handles.values():
        h.setup_signing(key, stamp)
    mission_s, wall_s = SIGNED_HEARTBEAT_WAIT
    wait = mission_s + station.clock.from_wall(wall_s)
    for h in handles.values():
        since = h.clock.now()
        if not h.wait(lambda h, since=since: h.heard_at.get("HEARTBEAT", -math.inf) > since, wait):
            raise preflight.PreflightError(
                f"vehicle {h.sysid}: no signed heartbeat after SETUP_SIGNING (another key?)"
            )


def wsn_navigator(
    mission: GcsMission, clock: Clock | None = None, faults: Faults | None = None
) -> WsnNavigator | None:
    """The WSN navigation of a mission with ``localization.enabled`` (None without), on
    ``clock`` (a wall clock at ``station.time_scale`` when None); its thread's unexpected
    exception is recorded in ``faults``."""
    loc = mission.scenario.localization
    if not loc.enabled:
        return None
    layout = builtin_layout(loc.layout).with_sigma(loc.sigma)
    room = RoomFrame(yaw=math.radians(mission.station.room_yaw_deg))
    clock = clock if clock is not None else mission_clock(mission)
    return WsnNavigator(layout, loc.estimator, loc.rate, room, clock, faults)


def connect_and_check(
    mission: GcsMission,
    station: StationLinks,
    key: SecretKey | None,
    nav: WsnNavigator | None = None,
    range_source=None,
):
    """Discovery and every preflight check: the handles in the mission's vehicle order, the
    links' radio budgets, the largest GUID_TIMEOUT [s] the vehicles reported, and each
    vehicle's EKF origin (lat, lon, alt) in that order. With ``nav``, the WSN estimates start
    flowing to the vehicles before their position is checked; their ranges come from
    ``range_source`` (a :class:`~flocking.gcs.range_source.RangeSource` given the handles in
    mission order: ``range_source(handles)``), by default what the vehicles relay."""
    st = mission.station
    sysids = [v.sysid for v in mission.vehicles]
    dup = preflight.mission_duplicates(sysids)
    if dup:
        raise preflight.PreflightError(f"duplicate system ids {dup} in the mission's [[vehicle]]")
    budgets = preflight.check_budget(mission, signed=key is not None)
    preflight.check_own_links(mission)
    clock = station.clock
    try:
        found = station.wait_for(sysids, clock.from_wall(st.discover_timeout))
    except TimeoutError as exc:  # not the user's input: the world's (exit 1)
        urls = ", ".join(dict.fromkeys(v.url for v in mission.vehicles))
        raise Unavailable(
            f"{exc} on {urls} within station.discover_timeout = {st.discover_timeout:g} s; "
            "check that they are on, that they send to this URL, and their SYSID_THISMAV"
        ) from None
    for h in found.values():
        h.timeout, h.retries = st.command_timeout, st.retries
    preflight.check_ids(station, found, clock.from_wall(ID_LISTEN))
    _signing(mission, station, found, key)
    position_wait = POSITION_WAIT[0] + clock.from_wall(POSITION_WAIT[1])
    if nav is not None:
        ordered = [found[s] for s in sysids]
        nav.attach(ordered, (range_source or MavlinkRangeSource)(ordered))
    guid_timeout: dict[int, float] = {}
    origins: dict[int, tuple[float, float, float]] = {}

    def check(h):
        preflight.check_vehicle(h, mission)
        guid_timeout[h.sysid] = preflight.guided_timeout(h, st.guid_timeout)
        if nav is not None:
            preflight.check_external_navigation(h, sysids.index(h.sysid), nav, position_wait)
        origins[h.sysid] = preflight.establish_origin(h, mission, st.origin_wait)
        preflight.set_rates(h, st.telemetry_hz)  # ArduCopter streams nothing unasked
        preflight.check_position(h, max(position_wait, clock.from_wall(st.origin_wait)))
        # again, with the EKF running: ArduCopter drops one taken just before its EKF started
        origins[h.sysid] = preflight.confirm_origin(h, mission, st.origin_wait) or origins[h.sysid]
        preflight.check_ready_to_arm(h, st.time_scale, st.origin_wait)
        preflight.check_home(h, st.origin_wait)

    # every vehicle at once (a lossy link's retries would add up); the first refusal in the
    # mission's order is reported
    run_parallel(clock, [lambda h=found[s]: check(h) for s in sysids], "preflight")
    preflight.check_shared_origin(mission, [origins[s] for s in sysids])
    return (
        [found[s] for s in sysids],
        budgets,
        max(guid_timeout.values()),
        [origins[s] for s in sysids],
    )


def vehicle_frames(mission: GcsMission, origins) -> list[RoomFrame]:
    """Each vehicle's local NED frame in the room: the room's origin is ``station.origin``,
    or the first vehicle's EKF origin without one (outdoors, every GPS-equipped vehicle set
    its own; :func:`~flocking.mavlink.frames.room_frames`)."""
    st = mission.station
    room_origin = st.origin if st.origin is not None else origins[0]
    return room_frames(math.radians(st.room_yaw_deg), room_origin, origins)


def fly_mission(
    mission: GcsMission,
    out: Path,
    status_stream=None,
    clock: Clock | None = None,
    observer=None,
    range_source=None,
) -> StationRun:
    """Fly ``mission`` and write the run folder ``out``. With ``localization.enabled``, the
    WSN ranges come from ``range_source(handles)`` (default: the vehicles relay them).

    ``clock`` is mission time for the station and everything it starts (``station.clock``'s
    at ``station.time_scale`` when None, :func:`mission_clock`; a
    :class:`~flocking.base.clock.LockstepClock` shared with simulated vehicles in tests).
    The calling thread is one of its participants.

    Raises
    ------
    PreflightError
        A check refused the fleet (nothing armed).
    FleetError
        Takeoff or landing failed (every reachable vehicle was told to land).
    KeyboardInterrupt
        After landing every vehicle.
    ThreadFault
        One of the station's threads (the setpoint sender, the status printer, the WSN
        estimator, a link's I/O thread, or the mission's own thread) raised an unexpected
        exception: the station stopped the mission, landed every vehicle it still hears, and
        wrote what it has (see :func:`end_on_fault`); the first fault is raised, its
        ``outcome`` says what was done.
    """
    clock = clock if clock is not None else mission_clock(mission)
    with clock.participant("station"), contextlib.ExitStack() as folder:
        return _fly(mission, Path(out), status_stream, clock, folder, observer, range_source)


def read_key(mission: GcsMission) -> SecretKey | None:
    """The fleet key of ``station.signing_key_file`` (None when ``off``); a file that is not
    a key (missing, a folder, a FIFO or device, over 4 kB, not UTF-8, empty) is refused."""
    key_path = mission.key_path()
    if key_path is None:
        return None
    return SecretKey.from_file(key_path, f"{mission.source}: station.signing_key_file {key_path}")


def _fly(
    mission: GcsMission,
    out: Path,
    status_stream,
    clock: Clock,
    folder: contextlib.ExitStack,
    observer=None,
    range_source=None,
) -> StationRun:
    # nothing is written before the checks pass: the .tlog is held in memory until then, and
    # the folder is created and locked (writing_folder) only once the fleet is ready to fly
    st = mission.station
    key = read_key(mission)
    check_out_dir(out)
    check_not_busy(out)
    faults = Faults(clock.notify, clock.now)  # every station thread records its fault here
    tlog = TlogWriter(None)
    video = station_video.open_video(mission, clock)  # a port in use: refused, nothing open
    try:
        station = StationLinks(open_links(mission, tlog, key, clock, faults), clock).start()
    except BaseException:
        if video is not None:
            video.stop()
        raise
    fleet = printer = None
    nav = wsn_navigator(mission, clock, faults)
    try:
        try:
            handles, budgets, guid_timeout, origins = connect_and_check(
                mission, station, key, nav, range_source
            )
        except Exception as exc:  # a refusal or a timeout may be a station thread's fault
            if faults.first is None:
                raise
            raise _settled(faults.first, "nothing had taken off; nothing written") from exc
        if faults.first is not None:
            raise _settled(faults.first, "nothing had taken off; nothing written")
        plan = station_plan(mission, lost_coast=guid_timeout)
        if nav is not None:
            preflight.warn_tolerance(mission, plan.slots, nav.layout)
        warm_up(plan)
        if video is not None:  # every vehicle's first frame, before anything is written
            frames = vehicle_frames(mission, origins)
            station_video.attach_video(video, mission, handles, frames, clock)
        folder.enter_context(writing_folder(out))  # lock, stale temporaries, no complete.json
        tlog.open(out / TLOG)
        room = vehicle_frames(mission, origins)

        def goals_of(q0, t0):
            return make_guidance(plan, q0, t0)[1].goals(plan.slots)

        fleet = MavlinkFleet(
            handles, room, clock, st.setpoint_hz, st.lost_timeout, goals_of, nav, faults
        )
        faults.now = fleet.clock  # faults are stamped in the mission's time from now on
        eyed = station_video.video_fleet(fleet, video, mission)
        if nav is not None:  # the reported height jitters with the fixes: allow 3 sd more
            fleet.takeoff_tolerance += 3.0 * max(nav.height_sd(i) for i in range(nav.n))
        printer = StatusPrinter(fleet, st.status_every, status_stream, clock, faults).start()
        flown = eyed if observer is None else observer.flying(eyed, plan, mission)
        if faults.first is not None:
            raise _fault_written(out, _settled(faults.first, "nothing had taken off"))
        t_takeoff = fleet.clock()
        log = fault = None
        try:
            log = fly_formation(flown, plan)
            landed = bool(log.lost) and plan.on_loss == "land"
            t_end_mission = fleet.clock()
            if st.land and not landed:
                flown.land(plan.land_timeout)
        except KeyboardInterrupt:
            _land_on_the_way_out(flown, plan.land_timeout)
            raise
        except Exception as exc:  # a FleetError; a station thread's fault; the mission's own
            fault = faults.first
            if fault is None and not isinstance(exc, FleetError):
                fault = faults.record(MISSION_THREAD, exc)
            if fault is None:
                _land_on_the_way_out(flown, plan.land_timeout)
                raise
            try:
                _land_on_the_way_out(flown, plan.land_timeout)
            except Exception as again:  # kept, after the first: the first is what is reported
                faults.record("station landing", again)
            if log is None:  # stopped in flight: the .tlog and the fault, no complete.json
                fault.outcome = _landing_outcome(fleet)
                raise _fault_written(out, fault) from (None if fault is exc else exc)
        t_down = fleet.clock()
        result = _result(mission, plan, log, fleet)
        station_metrics = _station_metrics(fleet, log, budgets, t_takeoff, t_end_mission, t_down)
        station_metrics["clock"] = st.clock
        if hasattr(clock, "held"):  # mission seconds the vehicles held the clock back
            station_metrics["clock_held"] = float(clock.held)
        if nav is not None:
            station_metrics["wsn"] = _wsn_metrics(fleet, nav, log)
        fault = faults.first  # one while the vehicles landed: the flight's record is whole
        if fault is not None:
            fault.outcome = _landing_outcome(fleet) + f"; {out} is complete"
            station_metrics["fault"] = fault.record()
        result = station_video.add_video_metrics(result, station_metrics, eyed, video, log, plan)
        result.metrics["station"] = station_metrics
        from flocking.formation.io import save_formation_run

        written = save_formation_run(out, result, marker=False)
        if fault is not None:
            written.append(_write_fault(out, fault))
        run = StationRun(result, station_metrics, fleet, out / TLOG)
    finally:
        if observer is not None:
            observer.stopped()
        if printer is not None:
            printer.stop()
        if fleet is not None:
            fleet.stop()
        if nav is not None:
            nav.stop()
        if video is not None:
            video.stop()
        station.stop()
        tlog.close()
    run.tlog_messages = tlog.count
    if fault is None and faults.first is not None:  # a thread failed as the station stopped
        fault = _settled(faults.first, f"after the flight; {out} is complete")
        written.append(_write_fault(out, fault))
    # last, once the .tlog is closed: a folder without complete.json is partial
    write_marker(out, [*(p.name for p in written), TLOG], kind="flight")
    if fault is not None:
        raise fault
    return run


def _settled(fault: ThreadFault, outcome: str) -> ThreadFault:
    fault.outcome = outcome
    return fault


def _fault_written(out: Path, fault: ThreadFault) -> ThreadFault:
    """``fault`` after writing it to ``out``/fault.json (the .tlog is closed after it); its
    outcome names the files the partial folder holds."""
    fault.outcome = (
        f"{fault.outcome}; {out} holds {TLOG} and {FAULT} (partial: no complete.json)"
    ).lstrip("; ")
    _write_fault(out, fault)
    return fault


def _write_fault(out: Path, fault: ThreadFault) -> Path:
    from flocking.runs.io import write_json

    write_json(fault.record(), out / FAULT)
    return out / FAULT


def _landing_outcome(fleet: MavlinkFleet) -> str:
    """What the landing after a fault achieved, from the vehicles' own reports."""
    up = [h.sysid for h in fleet.handles if h.armed]
    gone = [
        h.sysid
        for i, h in enumerate(fleet.handles)
        if i in fleet.lost or not getattr(h.link, "alive", True)
    ]
    words = "landed every vehicle it still hears"
    if gone:
        words += f" (vehicles {gone} not heard: left to their own failsafe)"
    still = [s for s in up if s not in gone]
    if still:
        words += f"; vehicles {still} still armed after the landing time"
    return words


def warm_up(plan: MissionPlan) -> None:
    """Run the guidance once on made-up positions before anything flies: its first call
    compiles the law (numba), which takes seconds of wall time a flight cannot stall for."""
    rng = np.random.default_rng(0)
    q0 = plan.slots + rng.uniform(-1.0, 1.0, plan.slots.shape)
    guidance, _ = make_guidance(plan, q0, 0.0)
    for k in range(2):
        guidance.setpoints(k / plan.guidance_hz, q0, np.zeros_like(q0))


def _land_on_the_way_out(fleet: MavlinkFleet, timeout: float) -> None:
    """Land every vehicle (Ctrl-C or a failed takeoff); a second Ctrl-C is ignored meanwhile."""
    print("flocking gcs: landing every vehicle", file=sys.stderr, flush=True)
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with contextlib.suppress(FleetError):
            fleet.land(timeout)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)


def _result(mission: GcsMission, plan: MissionPlan, log: MissionLog, fleet: MavlinkFleet):
    rec = fleet.frames.arrays()
    keep = (rec["t"] >= log.t_start - 1e-9) & (rec["t"] <= log.t[-1] + 1e-9)
    t, q, p, att = rec["t"][keep], rec["q"][keep], rec["p"][keep], rec["att"][keep]
    diameter = preset(mission.scenario.vehicles.preset).diameter
    goals = log.goals_at(t)
    metrics = flight_metrics(t, q, p, att, goals, plan.obstacles, diameter, plan.tolerance)
    s = mission.scenario
    metrics = {
        "scenario": s.name,
        "guidance": plan.guidance,
        "seed": s.seed,
        "preset": s.vehicles.preset,
        "assignment_objective": log.assignment.objective,
        "assignment_value": float(log.assignment.value),
        "assignment_total_distance": float(log.assignment.total),
        "time_reached_observed": None if log.t_reached is None else log.t_reached - log.t_start,
        "localization": s.localization.enabled,
        "source": "flight (reported by the vehicles over MAVLink)",
        **metrics,
        "on_loss": plan.on_loss,
        **log.loss_metrics(t, q, plan.tolerance),
        "global_guidance": plan.global_guidance,
        **log.planning_metrics(),
    }
    channels = {}
    if s.localization.enabled:
        metrics["source"] = (
            "flight (reported by the vehicles over MAVLink: their EKF, which flies on the "
            "station's WSN estimates, not the truth)"
        )
        q_est = rec["q_est"][keep]
        channels["q_est"] = q_est
        metrics["formation_rms_final_estimated"] = final_rms(q_est[-1], log.goals)
    step = np.linalg.norm(np.diff(q, axis=0), axis=2)
    path = np.concatenate([np.zeros((1, q.shape[1])), np.cumsum(step, axis=0)])
    clearance, inside = vehicle_obstacle_counts(q, plan.obstacles, plan.body_radius)
    traj = Trajectory(
        t=t, q=q, p=p, path=path, labels=None, target_q=None, target_p=None,
        stop_reason="duration", dt=float(np.median(np.diff(t))) if len(t) > 1 else 0.0,
        min_clearance_steps=clearance, inside_steps=inside,
        channels={"goal_q": goals, "att": att, "ok": rec["ok"][keep], **channels},
    )  # fmt: skip
    return FormationResult(s, plan, log, traj, metrics)


def final_rms(q: np.ndarray, goals: np.ndarray) -> float | None:
    """RMS distance [m] of the vehicles still in the formation from their slots.

    Parameters
    ----------
    q : (n, 3) ndarray, [m]
        Positions at one instant (NaN rows: not observed).
    goals : (n, 3) ndarray, [m]
        NaN rows: vehicles lost (in no formation), left out.

    Returns
    -------
    float or None
        None when no vehicle counts (every one lost or unobserved): never NaN.
    """
    counted = np.isfinite(q).all(axis=1) & np.isfinite(goals).all(axis=1)
    if not counted.any():
        return None
    return float(formation_rms_series(q[None, counted], goals[counted])[0])


def _wsn_metrics(fleet: MavlinkFleet, nav: WsnNavigator, log: MissionLog) -> dict[str, Any]:
    """Estimates sent (VISION_POSITION_ESTIMATE) per vehicle and their rate in the mission."""
    rates = nav.rate_achieved(fleet.clock_time_of(log.t_start), fleet.clock_time_of(log.t[-1]))
    return {
        "layout": nav.layout.name,
        "estimator": nav.method,
        "rate": nav.rate,
        "estimates_sent": [len(s) for s in nav.sent_at],
        "estimate_hz_achieved": rates,
    }


def _station_metrics(fleet, log, budgets, t_takeoff, t_end, t_down) -> dict[str, Any]:
    sends = np.array(fleet.send_times)
    in_mission = sends[(sends >= log.t_start) & (sends <= log.t[-1])]
    rate = None
    if len(in_mission) > 1:
        rate = float((len(in_mission) - 1) / (in_mission[-1] - in_mission[0]))
    return {
        "time_scale": fleet.time_scale,
        "setpoint_hz": fleet.setpoint_hz,
        "setpoint_hz_achieved": rate,
        "setpoints_sent": [int(x) for x in fleet.sent],
        "takeoff_time": float(log.t_start - t_takeoff),
        "mission_time": float(t_end - log.t_start),
        "landing_time": float(t_down - t_end),
        "lost": [int(fleet.handles[i].sysid) for i in log.lost],
        "events": [
            {"t": e.t, "sysid": e.sysid, "what": e.what, "silence": e.silence} for e in fleet.events
        ],
        "radio_budget": [
            {"url": b.url, "vehicles": b.vehicles, "bytes_per_s": b.budget.total} for b in budgets
        ],
    }
