"""The ground station's mission file: a formation scenario's tables plus ``[[vehicle]]`` and
``[station]``.

The formation tables (``[formation]``, ``[guidance]``, ``[assignment]``, ``[localization]``,
``[obstacles]``, ``[simulation]`` for the mission's ``duration`` and ``tolerance``) are read by
:func:`flocking.formation.scenario.formation_from_dict`, so a mission flies exactly what a
simulated formation run of the same tables flies. ``vehicles.count`` is the number of
``[[vehicle]]`` entries. With ``localization.enabled`` the station estimates the positions
from the WSN ranges and feeds them to the vehicles (:mod:`flocking.gcs.wsn_nav`). Bad input
raises :class:`~flocking.scenarios.ScenarioError` (one line naming the file, the key and the
problem).

Example::

    [[vehicle]]
    sysid = 1
    url = "udpin:127.0.0.1:14550"     # several vehicles may share one URL
    video = "127.0.0.1:15600"          # with [perception] camera = "on": where its frames arrive

    [station]
    sysid = 255                        # SYSID_MYGCS on every vehicle must equal this
    time_scale = 1.0                   # simulated vehicles' --time-scale (1 for real ones)
    clock = "wall"                     # or "vehicles": mission time keeps pace with the
                                       # vehicles' own clocks (simulated ones that can fall
                                       # behind time_scale on a loaded machine)
    setpoint_hz = 10.0
    link_rate = 7200.0                 # [B/s] radio budget limit per link (57.6 kbit/s SiK)
    lost_timeout = 3.0                 # [s] silent this long: lost
    guid_timeout = 0.5                 # [s] GUID_TIMEOUT written to every vehicle: how long
                                       # it flies on its last target through a gap
    on_loss = "hold"                   # or "land", or "reassign" (the others take new slots)
    takeoff_altitude = 1.5             # [m]
    signing_key_file = "fleet.key"     # or "off" (a warning)
    video_timeout = 1.0                # [s] a vehicle without a frame this long holds
    video_link_rate = 1250000.0        # [B/s] what one vehicle's video link carries

With ``[perception] camera = "on"`` the guidance avoids only the spheres the vehicles'
cameras report over their video links (:mod:`flocking.gcs.video_link`); every vehicle needs
its own ``video`` address (HOST:PORT the station listens on; ``flocking sitl --camera``
sends there), and ``[obstacles]`` are the truth the flight is judged on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from flocking.base.errors import UsageError
from flocking.formation.link_loss import ON_LOSS
from flocking.formation.plan import MissionPlan
from flocking.formation.scenario import FormationScenario, formation_from_dict
from flocking.mavlink.urls import parse_url
from flocking.mavlink.video import parse_address
from flocking.scenarios.overrides import apply_overrides
from flocking.scenarios.schema import ScenarioError, TableReader
from flocking.scenarios.toml_io import read_toml

BUILTIN_DIR = "builtin"
#: parameters the station checks that ArduPilot reads at boot only (``@RebootRequired: True``
#: in its parameter docs; VISO_TYPE: AP_VisualOdom picks its backend at start-up)
REBOOT_REQUIRED = frozenset({"VISO_TYPE"})
#: ``station.clock``: the wall clock, or one that keeps pace with the vehicles' clocks
CLOCKS = ("wall", "vehicles")
URL_KINDS = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "/dev/", "com")
MAX_BAUD = 12_000_000
#: [s] ArduCopter's range of GUID_TIMEOUT (its parameter docs: 0.1 to 5)
GUID_TIMEOUT_RANGE = (0.1, 5.0)
#: the largest value of each ``[station]`` number (the smallest is in StationConfig's doc)
STATION_MAX = {
    "component": 255,
    "time_scale": 100.0,
    "setpoint_hz": 1000.0,
    "telemetry_hz": 1000.0,
    "link_rate": 1e9,
    "lost_timeout": 3600.0,
    "loss_hold": 3600.0,
    "takeoff_altitude": 1000.0,
    "hold": 1e6,
    "retries": 100,
    "command_timeout": 60.0,
    "discover_timeout": 3600.0,
    "status_every": 3600.0,
    "video_timeout": 3600.0,
    "video_link_rate": 1e10,
}


@dataclass(frozen=True)
class VehicleEntry:
    """One ``[[vehicle]]``: its MAVLink system id and where the station reaches it.

    Attributes
    ----------
    sysid : int
        1..255.
    url : str
        pymavlink spelling: ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, or a
        serial device (``/dev/ttyUSB0``) with ``baud``; PORT in 1..65535.
    baud : int
        1..12000000.
    video : str or None
        ``HOST:PORT`` where the station listens for this vehicle's camera frames (UDP,
        :mod:`flocking.mavlink.video`); needed with ``[perception] camera = "on"``.
    """

    sysid: int
    url: str
    baud: int = 57600
    video: str | None = None


@dataclass(frozen=True)
class StationConfig:
    """``[station]``: the ground station's ids, rates, limits and policies.

    Attributes
    ----------
    sysid, component : int
        The station's MAVLink ids, 1..255 and 0..255 (vehicles' SYSID_MYGCS must equal
        ``sysid``).
    time_scale : float
        Simulated seconds per wall second of the vehicles (1 for real vehicles), in
        (0, 100]; the mission clock, heartbeats and the link-loss timeout run on it.
    clock : str
        ``"wall"``: mission time is the wall clock times ``time_scale``; ``"vehicles"``: it
        runs so, but never more than half a second ahead of the slowest vehicle's own clock
        (:class:`~flocking.base.vehicle_clock.VehicleClock`): for simulated vehicles that
        fall behind ``time_scale`` when the machine is loaded (ArduPilot SITL at
        ``--speedup``).
    setpoint_hz : float, [Hz]
        SET_POSITION_TARGET_LOCAL_NED per vehicle (mission time), in (0, 1000].
    telemetry_hz : float, [Hz]
        LOCAL_POSITION_NED and ATTITUDE asked of each vehicle (SET_MESSAGE_INTERVAL), in
        (0, 1000].
    link_rate : float, [B/s]
        What one link carries, in (0, 1e9]; preflight refuses a radio budget above it.
    lost_timeout : float, [s]
        A vehicle silent this long (mission time) is lost; in (0, 3600].
    guid_timeout : float, [s]
        GUID_TIMEOUT, written to every vehicle in preflight and read back, in [0.1, 5]
        (ArduCopter's range). A vehicle whose setpoint stream stops (a radio gap, a stall of
        the station) flies on its last target this long, extrapolating it (ArduCopter moves a
        position target by its velocity and the velocity by its acceleration), then holds the
        position target it has reached. ArduCopter's default, 3 s, carried one vehicle 3.5 m
        past its target towards another through a 1.2 s stall (docs/ardupilot.md); a lost
        vehicle's sphere covers this much travel too.
    on_loss : {"hold", "land", "reassign"}
        What the other vehicles do when one is lost: hold (``loss_hold``, then land), land,
        or take new slots and fly on (``MissionPlan.on_loss``); with hold and reassign the
        lost vehicle is an obstacle for them (:mod:`flocking.formation.link_loss`).
    loss_hold : float, [s]
        With ``on_loss = "hold"``: how long they hold before landing; in [0, 3600].
    takeoff_altitude : float, [m]
        In (0, 1000].
    hold : float, [s]
        The mission ends once the formation has been held (RMS below the tolerance) this
        long, in [0, 1e6]; 0: fly the whole ``simulation.duration``.
    land : bool
        Land every vehicle at the end of the mission.
    room_yaw_deg : float, [deg]
        Angle from East to the room's x-axis, counter-clockwise, in [-360, 360].
    origin : (lat, lon, alt) [deg, deg, m], or None
        The room's origin, sent to every vehicle as its EKF origin (SET_GPS_GLOBAL_ORIGIN:
        indoors, without GPS). A vehicle that set its own (GPS) keeps it, and the station
        places it in the room through its origin. None (the key left out, outdoors): every
        vehicle's own origin is read and the first vehicle's is the room's.
    origin_wait : float, [s] wall
        How long preflight waits for a vehicle's EKF origin and first position (a
        GPS-equipped ArduCopter sets its origin about 20 s after boot).
    signing_key_file : str
        Path of the fleet key (64 hex digits or a passphrase; a regular UTF-8 file of at
        most 4 kB, not empty), or ``"off"``; relative paths are from the mission file's
        folder. Read before anything is opened or written.
    set_params : dict name -> value
        Parameters the station writes on every vehicle before its checks (e.g. FS_GCS_ENABLE
        = 5); the checks read them back. None of :data:`REBOOT_REQUIRED` (a value written
        now would take effect only at the next boot).
    retries : int
        Extra attempts of a command or request that got no answer, 0..100.
    command_timeout : float, [s] wall
        Wait for an answer per attempt, in (0, 60].
    discover_timeout : float, [s] wall
        How long the station listens for every vehicle's heartbeat, in (0, 3600]; a vehicle
        not heard by then ends the command with exit code 1, nothing written.
    status_every : float, [s] wall between status blocks (0: none), in [0, 3600]
    video_timeout : float, [s]
        With cameras: a vehicle none of whose frames was processed for this long (mission
        time) holds position until its video is back (:mod:`flocking.gcs.video_fleet`); in
        (0, 3600].
    video_link_rate : float, [B/s]
        What one vehicle's video link carries, in (0, 1e10]; preflight refuses a camera
        whose byte rate (:func:`flocking.mavlink.video.byte_rate`) is above it.
    """

    sysid: int = 255
    component: int = 190
    time_scale: float = 1.0
    clock: str = "wall"
    setpoint_hz: float = 10.0
    telemetry_hz: float = 10.0
    link_rate: float = 7200.0
    lost_timeout: float = 3.0
    guid_timeout: float = 0.5
    on_loss: str = MissionPlan.on_loss
    loss_hold: float = 5.0  # the station's own: the plan's None holds to the end of duration
    takeoff_altitude: float = 1.5
    hold: float = MissionPlan.hold
    land: bool = True
    room_yaw_deg: float = 0.0
    origin: tuple[float, float, float] | None = None
    origin_wait: float = 30.0
    signing_key_file: str = "off"
    set_params: dict[str, float] = field(default_factory=dict)
    retries: int = 5
    command_timeout: float = 1.0
    discover_timeout: float = 15.0
    status_every: float = 1.0
    video_timeout: float = 1.0
    video_link_rate: float = 1.25e6


@dataclass(frozen=True)
class GcsMission:
    """A resolved mission file."""

    scenario: FormationScenario
    vehicles: tuple[VehicleEntry, ...]
    station: StationConfig
    source: str
    folder: Path

    def key_path(self) -> Path | None:
        """The signing key file (relative paths from the mission's folder), or None when ``off``."""
        if self.station.signing_key_file == "off":
            return None
        p = Path(self.station.signing_key_file)
        return p if p.is_absolute() else self.folder / p


def builtin_missions() -> list[str]:
    """Names of the built-in missions."""
    folder = resources.files("flocking.gcs") / BUILTIN_DIR
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_mission(spec: str, overrides: list[str] | None = None) -> GcsMission:
    """A built-in mission or a TOML file, with ``--set KEY=VALUE`` overrides."""
    if spec in builtin_missions():
        ref = resources.files("flocking.gcs") / BUILTIN_DIR / f"{spec}.toml"
        with resources.as_file(ref) as path:
            raw, source, folder = read_toml(Path(path)), f"{spec} (built-in)", Path.cwd()
    else:
        path = Path(spec)
        if not path.is_file():
            raise ScenarioError(
                f"{spec}: neither a file nor a built-in mission ({', '.join(builtin_missions())})"
            )
        raw, source, folder = read_toml(path), str(path), path.parent
    raw = apply_overrides(raw, list(overrides or []), source)
    return mission_from_dict(raw, source, folder)


def mission_from_dict(d: dict[str, Any], source: str, folder: Path | None = None) -> GcsMission:
    """Validate a mission dictionary (the TOML file's content)."""
    rd = TableReader(source)
    d = dict(d)
    raw_vehicles = d.pop("vehicle", None)
    raw_station = d.pop("station", {})
    if not isinstance(raw_vehicles, list) or not raw_vehicles:
        raise rd.fail("vehicle", "at least one [[vehicle]] table (sysid, url) is required")
    vehicles = []
    for k, v in enumerate(raw_vehicles):
        path = f"vehicle[{k}]"
        rd.table(v, path, {"sysid", "url", "baud", "video"})
        sysid = rd.integer(v, "sysid", f"{path}.sysid", minimum=1)
        if sysid > 255:
            raise rd.fail(f"{path}.sysid", f"must be <= 255, got {sysid}")
        url = rd.string(v, "url", f"{path}.url")
        try:  # the kind, HOST:PORT, a port in 1..65535
            parse_url(url, f"{path}.url")
        except UsageError as exc:
            raise rd.fail(f"{path}.url", exc.problem) from None
        baud = rd.integer(v, "baud", f"{path}.baud", 57600, minimum=1)
        if baud > MAX_BAUD:
            raise rd.fail(f"{path}.baud", f"must be <= {MAX_BAUD}, got {baud}")
        video_at = None
        if "video" in v:
            video_at = rd.string(v, "video", f"{path}.video")
            try:
                parse_address(video_at, f"{path}.video")
            except UsageError as exc:
                raise rd.fail(f"{path}.video", exc.problem) from None
        vehicles.append(VehicleEntry(sysid, url, baud, video_at))
    station = _station(rd, raw_station)
    if "faults" in d:
        raise rd.fail(
            "faults",
            "simulation only (flocking formation); the station's policy is station.on_loss",
        )
    vt = dict(d.get("vehicles", {}))
    vt["count"] = len(vehicles)
    d["vehicles"] = vt
    scenario = formation_from_dict(d, source)
    if scenario.perception.camera == "on":
        _check_video(rd, vehicles)
    return GcsMission(scenario, tuple(vehicles), station, source, folder or Path.cwd())


def _check_video(rd: TableReader, vehicles: list[VehicleEntry]) -> None:
    """Cameras on: every vehicle has a ``video`` address of its own."""
    seen: dict[tuple[str, int], int] = {}
    for k, v in enumerate(vehicles):
        if v.video is None:
            raise rd.fail(
                f"vehicle[{k}].video",
                'perception.camera = "on" needs where each vehicle\'s video arrives '
                '(video = "HOST:PORT", one port per vehicle)',
            )
        addr = parse_address(v.video, f"vehicle[{k}].video")
        if addr in seen:
            raise rd.fail(
                f"vehicle[{k}].video",
                f"{v.video} is vehicle[{seen[addr]}]'s too; each vehicle's video needs its "
                "own port",
            )
        seen[addr] = k


def _station(rd: TableReader, s: Any) -> StationConfig:
    allowed = {f for f in StationConfig.__dataclass_fields__}
    s = rd.table(s, "station", allowed)
    d = StationConfig()
    on_loss = rd.string(s, "on_loss", "station.on_loss", d.on_loss, choices=ON_LOSS)
    params = s.get("set_params", {})
    if not isinstance(params, dict):
        raise rd.fail("station.set_params", "must be a table of NAME = value")
    for k in params:
        if len(k) > 16:
            raise rd.fail(f"station.set_params.{k}", "a MAVLink parameter name has <= 16 chars")
    set_params = {k.upper(): rd.number(params, k, f"station.set_params.{k}") for k in params}
    for k in set_params:
        if k == "GUID_TIMEOUT":
            raise rd.fail(
                "station.set_params.GUID_TIMEOUT",
                "the station writes GUID_TIMEOUT itself; set it with station.guid_timeout",
            )
        if k in REBOOT_REQUIRED:
            raise rd.fail(
                f"station.set_params.{k}",
                f"{k} takes effect only at boot (ArduPilot: RebootRequired), so the station "
                "cannot set it for this flight; set it on the vehicle and reboot it",
            )
    sysid = rd.integer(s, "sysid", "station.sysid", d.sysid, minimum=1)
    if sysid > 255:
        raise rd.fail("station.sysid", f"must be <= 255, got {sysid}")
    origin = None
    if "origin" in s:
        origin = rd.vector(s, "origin", "station.origin", 3, None)
        if not (-90 <= origin[0] <= 90 and -180 <= origin[1] <= 180):
            raise rd.fail("station.origin", f"latitude/longitude out of range: {list(origin)}")
    cfg = StationConfig(
        sysid=sysid,
        component=rd.integer(s, "component", "station.component", d.component, minimum=0),
        time_scale=rd.number(s, "time_scale", "station.time_scale", d.time_scale, positive=True),
        clock=rd.string(s, "clock", "station.clock", d.clock, choices=CLOCKS),
        setpoint_hz=rd.number(
            s, "setpoint_hz", "station.setpoint_hz", d.setpoint_hz, positive=True
        ),
        telemetry_hz=rd.number(
            s, "telemetry_hz", "station.telemetry_hz", d.telemetry_hz, positive=True
        ),
        link_rate=rd.number(s, "link_rate", "station.link_rate", d.link_rate, positive=True),
        lost_timeout=rd.number(
            s, "lost_timeout", "station.lost_timeout", d.lost_timeout, positive=True
        ),
        guid_timeout=rd.number(s, "guid_timeout", "station.guid_timeout", d.guid_timeout),
        on_loss=on_loss,
        loss_hold=rd.number(s, "loss_hold", "station.loss_hold", d.loss_hold, nonneg=True),
        takeoff_altitude=rd.number(
            s, "takeoff_altitude", "station.takeoff_altitude", d.takeoff_altitude, positive=True
        ),
        hold=rd.number(s, "hold", "station.hold", d.hold, nonneg=True),
        land=rd.boolean(s, "land", "station.land", d.land),
        room_yaw_deg=rd.number(s, "room_yaw_deg", "station.room_yaw_deg", d.room_yaw_deg),
        origin=origin,
        origin_wait=rd.number(
            s, "origin_wait", "station.origin_wait", d.origin_wait, positive=True
        ),
        signing_key_file=rd.string(
            s, "signing_key_file", "station.signing_key_file", d.signing_key_file
        ),
        set_params=set_params,
        retries=rd.integer(s, "retries", "station.retries", d.retries, minimum=0),
        command_timeout=rd.number(
            s, "command_timeout", "station.command_timeout", d.command_timeout, positive=True
        ),
        discover_timeout=rd.number(
            s, "discover_timeout", "station.discover_timeout", d.discover_timeout, positive=True
        ),
        status_every=rd.number(
            s, "status_every", "station.status_every", d.status_every, nonneg=True
        ),
        video_timeout=rd.number(
            s, "video_timeout", "station.video_timeout", d.video_timeout, positive=True
        ),
        video_link_rate=rd.number(
            s, "video_link_rate", "station.video_link_rate", d.video_link_rate, positive=True
        ),
    )
    for name, top in STATION_MAX.items():
        value = getattr(cfg, name)
        if value > top:
            raise rd.fail(f"station.{name}", f"must be <= {top:g}, got {value:g}")
    low, high = GUID_TIMEOUT_RANGE
    if not low <= cfg.guid_timeout <= high:
        raise rd.fail(
            "station.guid_timeout",
            f"must lie in [{low:g}, {high:g}] (ArduCopter's GUID_TIMEOUT range), "
            f"got {cfg.guid_timeout:g}",
        )
    if abs(cfg.room_yaw_deg) > 360:
        raise rd.fail("station.room_yaw_deg", f"must lie in [-360, 360], got {cfg.room_yaw_deg:g}")
    return cfg
