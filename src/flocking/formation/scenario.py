"""Formation scenarios: the TOML format of ``flocking formation``, validated and fully resolved.

Every field has its default filled in, so that writing a scenario back out and reading it again
gives the same flight. Lengths in metres, angles in degrees in the file (radians inside), rates in
hertz. Bad input raises :class:`~flocking.scenarios.ScenarioError` with one line naming the
source, the key and the problem, as flocking scenarios do.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from flocking.engine.safety import SAFETY_MODES
from flocking.formation.errors import FormationError
from flocking.formation.guidance import LAWS
from flocking.formation.link_loss import ON_LOSS
from flocking.formation.nav import GLOBAL_MODES
from flocking.formation.plan import MissionPlan
from flocking.formation.room import ROOMS, room_box, with_walls
from flocking.formation.slots import TABLES, FormationSpec
from flocking.localization import METHODS
from flocking.perception.config import PerceptionTable, read_perception
from flocking.quad.fleet import LoopRates
from flocking.quad.params import PRESETS
from flocking.scenarios.schema import ScenarioError, TableReader

OBJECTIVES = ("paper", "sum", "sumsq", "bottleneck")

ROOM_LAYOUTS = ("paper-room", "box")  # the 3D layouts of flocking.localization
TOP_KEYS = {
    "name", "description", "seed", "formation", "vehicles", "guidance", "assignment",
    "localization", "obstacles", "simulation", "faults", "perception", "room",
}  # fmt: skip


@dataclass(frozen=True)
class FormationTable:
    """``[formation]``: the slot table and where it is placed (see :class:`FormationSpec`).

    Attributes
    ----------
    table : {"paper", "paper-literal", "layers"}
        The paper's table corrected (slots 4 and 6 at y = -L), as printed, or layers at
        three heights.
    L : float, [m]
        Row spacing of the paper tables.
    beta_deg : float, [deg]
        The paper's angle (its input "c"); 30 deg makes an exact triangular lattice.
    H0 : float, [m]
        Height of the (front) layer.
    H : float, [m]
        Layer step of "layers".
    L1 : float, [m]
        Between layers, along the heading ("layers").
    L2 : float, [m]
        Within a layer ("layers").
    centre : (3,) list, [m]
        The formation frame's origin in the room (ENU).
    heading_deg : float, [deg]
        The formation's forward axis, counter-clockwise from east.
    """

    table: str = "paper"
    L: float = 2.0
    beta_deg: float = 30.0
    H0: float = 2.0
    H: float = 0.5
    L1: float = 2.0
    L2: float = 4.0 * math.tan(math.radians(30.0))
    centre: tuple[float, float, float] = (5.0, 4.0, 0.0)
    heading_deg: float = 90.0

    def spec(self, count: int) -> FormationSpec:
        """The :class:`FormationSpec` of this table for ``count`` vehicles (angles in radians)."""
        return FormationSpec(
            table=self.table, L=self.L, beta=math.radians(self.beta_deg), H0=self.H0, H=self.H,
            L1=self.L1, L2=self.L2, centre=self.centre, heading=math.radians(self.heading_deg),
            count=count,
        )  # fmt: skip


@dataclass(frozen=True)
class VehiclesTable:
    """``[vehicles]``: how many, which airframe, where they hover at the start.

    Attributes
    ----------
    count : int
        Triangular counts (1, 3, 6, 10, ...) for the paper and layers tables; 2..1000.
    preset : str
        Airframe: "iris" (ArduCopter class) or "cf2x" (Crazyflie).
    region : (lower corner, upper corner), each (3,) list, [m]
        Hovering starts, uniform at random (lower z > 0).
    min_separation : float, [m]
        Smallest distance between two starts.
    velocity_noise : float, [m/s]
        Noise of the velocities the vehicles report.
    """

    count: int = 6
    preset: str = "iris"
    region: tuple[tuple[float, ...], tuple[float, ...]] = ((1.0, 0.0, 1.0), (9.0, 8.0, 3.0))
    min_separation: float = 1.5
    velocity_noise: float = 0.0


@dataclass(frozen=True)
class GuidanceTable:
    """``[guidance]``: the law that flies the vehicles to their slots.

    Attributes
    ----------
    law : str
        "fmoa", "olfati-saber", "direct" (the gamma term alone) or "capt" (CAPT's
        synchronised straight lines).
    rate : float, [Hz]
        Guidance rate; divides ``simulation.physics_hz``.
    max_speed : float, [m/s]
        The reference's speed limit (WPNAV_SPEED).
    max_accel : float, [m/s^2]
        Its acceleration limit (WPNAV_ACCEL); CAPT's too.
    leash : float, [m]
        How far the reference may run from its vehicle.
    safety : {"on", "off"}
        The barrier filter of :mod:`flocking.engine.safety` on the references.
    d_safe : float, [m]
        Its separation; 0: the preset's diameter + 0.3 m.
    lost_travel_cap : float, [m]
        Largest growth of a lost vehicle's sphere; 0: last speed^2 / (2 max_accel) + leash.
    params : table name -> number
        Any parameter of the law (``d`` and ``r`` are set from the slots).
    global_ : {"off", "per-agent"}
        The TOML key ``global`` (as a flocking scenario's ``[guidance] global``): "per-agent"
        steers each vehicle along its own path to its slot, planned in 3D round the spheres
        (:mod:`flocking.formation.nav`); not with ``law = "capt"`` nor the camera on.
    resolution : float, [m]
        Cell side of that plan's grid, > 0.
    margin : float, [m]
        The grid reaches this far beyond the starts, the slots and the spheres (and stops at
        the floor).
    """

    law: str = MissionPlan.guidance
    rate: float = MissionPlan.guidance_hz
    max_speed: float = MissionPlan.max_speed
    max_accel: float = MissionPlan.max_accel
    leash: float = MissionPlan.leash
    safety: str = "on"
    d_safe: float = 0.0  # 0: the preset's diameter + 0.3 m
    lost_travel_cap: float = 0.0  # 0: last speed^2 / (2 max_accel) + leash
    params: dict[str, float] = field(default_factory=dict)
    global_: str = MissionPlan.global_guidance
    resolution: float = MissionPlan.nav_resolution
    margin: float = MissionPlan.nav_margin

    def safety_distance(self, diameter: float, allowance: float) -> float | None:
        """The plan's ``d_safe`` [m]: None with ``safety = "off"`` (the one place the file's
        switch becomes the plan's encoding), else ``d_safe``, or ``diameter + allowance`` [m]
        when it is 0."""
        if self.safety == "off":
            return None
        return self.d_safe or diameter + allowance

    def travel_cap(self) -> float | None:
        """The plan's ``lost_travel_cap`` [m]: None (the default cap) when the file's is 0."""
        return self.lost_travel_cap or None


GUIDANCE_KEYS = {"global"} | {x.name for x in fields(GuidanceTable) if x.name != "global_"}


@dataclass(frozen=True)
class LocalizationTable:
    """``[localization]``: WSN positions in the loop.

    Attributes
    ----------
    enabled : bool
        Fly on WSN position estimates instead of the true positions.
    layout : {"paper-room", "box"}
        The 23-node room of the paper's Sec. 5.2, or a box.
    estimator : str
        Any of ``flocking localize``'s methods ("paper", "lls", "nls", ...).
    sigma : float, [m]
        Ranging noise.
    rate : float, [Hz]
        Position fixes per second.
    """

    enabled: bool = False
    layout: str = "paper-room"
    estimator: str = "nls"
    sigma: float = 0.1
    rate: float = 10.0


@dataclass(frozen=True)
class SimulationTable:
    """``[simulation]``: rates and the mission's length.

    Attributes
    ----------
    duration : float, [s]
        From the slot assignment on; ``duration * physics_hz`` at most 1e10 steps, and the
        recorded frames within this machine's memory.
    physics_hz : int, [Hz]
        Rigid-body integration rate, at most 100000.
    monitor_hz : int, [Hz]
        The record and the safety counts; divides ``physics_hz``.
    tolerance : float, [m]
        Formation RMS that counts as formed.
    """

    duration: float = MissionPlan.duration
    physics_hz: int = 1000
    monitor_hz: int = 50
    tolerance: float = MissionPlan.tolerance


@dataclass(frozen=True)
class FaultsTable:
    """``[faults]`` (simulation only): vehicles whose radio dies, and the mission's policy.

    Attributes
    ----------
    on_loss : {"hold", "land", "reassign"}
        What the others do (``MissionPlan.on_loss``; the ground station's is
        ``[station] on_loss``).
    lose : tuple of (vehicle, at)
        Vehicle index (0-based, as in the run's arrays) and the simulated time [s] at which
        its radio dies (``lose = [{vehicle = 2, at = 8.0}]``). The simulator's vehicles start
        hovering and are assigned their slots at t = 0, so it is also the time from the
        assignment.
    """

    on_loss: str = MissionPlan.on_loss
    lose: tuple[tuple[int, float], ...] = ()


@dataclass(frozen=True)
class FormationScenario:
    """A complete, resolved formation scenario.

    Attributes
    ----------
    name : str
    description : str
    seed : int
        Starts and ranging noise: the same for every guidance law.
    assignment : {"paper", "sum", "sumsq", "bottleneck"}
        ``[assignment] objective``: the paper's rule, or the optimal assignment of least total,
        squared total or longest distance.
    formation, vehicles, guidance, localization, spheres, simulation, faults, perception
        The tables of the file (``[perception]``: :mod:`flocking.perception.config`).
    room : {"none", "paper-room"}
        ``[room] layout``: the room the vehicles fly in. ``"paper-room"``: the paper's
        10 x 8 x 3 m room (the box the cameras render); the guidance keeps each vehicle as far
        from its floor and ceiling as from an obstacle (:mod:`flocking.formation.room`).
        ``"none"``: free space.
    """

    name: str
    description: str
    seed: int
    formation: FormationTable
    vehicles: VehiclesTable
    guidance: GuidanceTable
    assignment: str
    localization: LocalizationTable
    spheres: tuple[tuple[tuple[float, float, float], float], ...]
    simulation: SimulationTable
    faults: FaultsTable = field(default_factory=FaultsTable)
    perception: PerceptionTable = field(default_factory=PerceptionTable)
    room: str = "none"

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped dictionary (every default present)."""
        return {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "formation": _lists(asdict(self.formation)),
            "vehicles": _lists(asdict(self.vehicles)),
            "guidance": _guidance_dict(self.guidance),
            "assignment": {"objective": self.assignment},
            "localization": asdict(self.localization),
            "obstacles": {"spheres": [{"center": list(c), "radius": r} for c, r in self.spheres]},
            "simulation": asdict(self.simulation),
            "faults": {
                "on_loss": self.faults.on_loss,
                "lose": [{"vehicle": v, "at": t} for v, t in self.faults.lose],
            },
            "perception": self.perception.to_dict(),
            "room": {"layout": self.room},
        }


def _guidance_dict(g: GuidanceTable) -> dict[str, Any]:
    d = _lists(asdict(g))
    d["global"] = d.pop("global_")
    return d


def _lists(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _lists(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_lists(v) for v in x]
    return x


def _numbers(rd: TableReader, d: dict, cls: type, prefix: str, skip: set[str]) -> dict[str, Any]:
    default = cls()
    out = {}
    for f in fields(cls):
        if f.name in skip:
            continue
        v = getattr(default, f.name)
        if isinstance(v, bool):
            out[f.name] = rd.boolean(d, f.name, f"{prefix}.{f.name}", v)
        elif isinstance(v, int):
            out[f.name] = rd.integer(d, f.name, f"{prefix}.{f.name}", v, minimum=1)
        elif isinstance(v, float):
            out[f.name] = rd.number(d, f.name, f"{prefix}.{f.name}", v)
    return out


def formation_from_dict(d: dict[str, Any], source: str) -> FormationScenario:
    """Validate a TOML dictionary and return the resolved :class:`FormationScenario`."""
    rd = TableReader(source)
    rd.table(d, "", TOP_KEYS)
    name = rd.string(d, "name", "name", "unnamed")
    description = rd.string(d, "description", "description", "")
    seed = rd.integer(d, "seed", "seed", 0, minimum=0)

    f = rd.table(d.get("formation", {}), "formation", {x.name for x in fields(FormationTable)})
    beta = rd.number(f, "beta_deg", "formation.beta_deg", FormationTable.beta_deg)
    if not 0.0 < beta < 90.0:
        raise rd.fail("formation.beta_deg", f"must lie in (0, 90) degrees, got {beta:g}")
    ft = FormationTable(
        table=rd.string(f, "table", "formation.table", "paper", choices=TABLES),
        centre=rd.vector(f, "centre", "formation.centre", 3, FormationTable.centre),
        **_numbers(rd, f, FormationTable, "formation", {"table", "centre"}),
    )

    v = rd.table(d.get("vehicles", {}), "vehicles", {x.name for x in fields(VehiclesTable)})
    vd = VehiclesTable()
    region = v.get("region", [list(vd.region[0]), list(vd.region[1])])
    if not isinstance(region, list) or len(region) != 2:
        raise rd.fail(
            "vehicles.region", f"must be [[lower corner], [upper corner]], got {region!r}"
        )
    lo = rd.vector({"v": region[0]}, "v", "vehicles.region[0]", 3)
    hi = rd.vector({"v": region[1]}, "v", "vehicles.region[1]", 3)
    if any(h <= lo_ for lo_, h in zip(lo, hi, strict=True)):
        raise rd.fail("vehicles.region", f"upper corner {list(hi)} must exceed lower {list(lo)}")
    if lo[2] <= 0:
        raise rd.fail(
            "vehicles.region", "vehicles start hovering: the lower corner's z must be > 0"
        )
    vt = VehiclesTable(
        count=rd.integer(v, "count", "vehicles.count", vd.count, minimum=2),
        preset=rd.string(v, "preset", "vehicles.preset", vd.preset, choices=tuple(PRESETS)),
        region=(lo, hi),
        min_separation=rd.number(
            v, "min_separation", "vehicles.min_separation", vd.min_separation, nonneg=True
        ),
        velocity_noise=rd.number(
            v, "velocity_noise", "vehicles.velocity_noise", vd.velocity_noise, nonneg=True
        ),
    )

    g = rd.table(d.get("guidance", {}), "guidance", GUIDANCE_KEYS)
    gd = GuidanceTable()
    params = rd.table(g.get("params", {}), "guidance.params", _law_param_names())
    gt = GuidanceTable(
        law=rd.string(g, "law", "guidance.law", gd.law, choices=LAWS),
        rate=rd.number(g, "rate", "guidance.rate", gd.rate, positive=True),
        max_speed=rd.number(g, "max_speed", "guidance.max_speed", gd.max_speed, positive=True),
        max_accel=rd.number(g, "max_accel", "guidance.max_accel", gd.max_accel, positive=True),
        leash=rd.number(g, "leash", "guidance.leash", gd.leash, positive=True),
        safety=rd.string(g, "safety", "guidance.safety", gd.safety, choices=SAFETY_MODES),
        d_safe=rd.number(g, "d_safe", "guidance.d_safe", gd.d_safe, nonneg=True),
        lost_travel_cap=rd.number(
            g, "lost_travel_cap", "guidance.lost_travel_cap", gd.lost_travel_cap, nonneg=True
        ),
        params={k: rd.number(params, k, f"guidance.params.{k}") for k in params},
        global_=rd.string(g, "global", "guidance.global", gd.global_, choices=GLOBAL_MODES),
        resolution=rd.number(g, "resolution", "guidance.resolution", gd.resolution, positive=True),
        margin=rd.number(g, "margin", "guidance.margin", gd.margin, nonneg=True),
    )

    a = rd.table(d.get("assignment", {}), "assignment", {"objective"})
    objective = rd.string(
        a, "objective", "assignment.objective", MissionPlan.assignment, choices=OBJECTIVES
    )

    lo_ = rd.table(
        d.get("localization", {}), "localization", {x.name for x in fields(LocalizationTable)}
    )
    ld = LocalizationTable()
    lt = LocalizationTable(
        enabled=rd.boolean(lo_, "enabled", "localization.enabled", ld.enabled),
        layout=rd.string(lo_, "layout", "localization.layout", ld.layout, choices=ROOM_LAYOUTS),
        estimator=rd.string(
            lo_, "estimator", "localization.estimator", ld.estimator, choices=tuple(METHODS)
        ),
        sigma=rd.number(lo_, "sigma", "localization.sigma", ld.sigma, positive=True),
        rate=rd.number(lo_, "rate", "localization.rate", ld.rate, positive=True),
    )

    o = rd.table(d.get("obstacles", {}), "obstacles", {"spheres"})
    spheres = []
    raw = o.get("spheres", [])
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise rd.fail("obstacles.spheres", "must be an array of tables ([[obstacles.spheres]])")
    for k, s in enumerate(raw):
        path = f"obstacles.spheres[{k}]"
        rd.table(s, path, {"center", "radius"})
        spheres.append(
            (rd.vector(s, "center", f"{path}.center", 3),
             rd.number(s, "radius", f"{path}.radius", positive=True))
        )  # fmt: skip

    s = rd.table(d.get("simulation", {}), "simulation", {x.name for x in fields(SimulationTable)})
    sd = SimulationTable()
    st = SimulationTable(
        duration=rd.number(s, "duration", "simulation.duration", sd.duration, positive=True),
        physics_hz=rd.integer(s, "physics_hz", "simulation.physics_hz", sd.physics_hz, minimum=1),
        monitor_hz=rd.integer(s, "monitor_hz", "simulation.monitor_hz", sd.monitor_hz, minimum=1),
        tolerance=rd.number(s, "tolerance", "simulation.tolerance", sd.tolerance, positive=True),
    )
    _check_work(rd, vt, st)
    try:
        LoopRates(st.physics_hz, LoopRates.rate_hz, LoopRates.attitude_hz, LoopRates.position_hz)
    except ValueError as exc:
        raise rd.fail("simulation.physics_hz", str(exc)) from None
    if st.physics_hz % st.monitor_hz:
        raise rd.fail("simulation.monitor_hz", f"must divide physics_hz = {st.physics_hz}")
    if gt.rate != int(gt.rate) or st.physics_hz % int(gt.rate):
        raise rd.fail("guidance.rate", f"must divide physics_hz = {st.physics_hz}, got {gt.rate:g}")
    if st.duration * gt.rate < 1:
        raise rd.fail("simulation.duration", f"shorter than one guidance step 1/{gt.rate:g} s")

    faults = _faults(rd, d.get("faults", {}), vt.count)
    perception = read_perception(d.get("perception", {}), source)
    r = rd.table(d.get("room", {}), "room", {"layout"})
    room = rd.string(r, "layout", "room.layout", "none", choices=ROOMS)
    if gt.global_ != "off" and gt.law == "capt":
        raise rd.fail(
            "guidance.global",
            f'"{gt.global_}" needs a law (fmoa, olfati-saber, direct): capt '
            "flies open-loop straight lines",
        )
    if gt.global_ != "off" and perception.camera == "on":
        raise rd.fail(
            "guidance.global",
            f'"{gt.global_}" plans round the spheres it is given; with perception.camera = "on" '
            'the guidance knows none at the start (set one of them "off")',
        )
    if perception.camera == "on" and gt.law == "capt":
        raise rd.fail(
            "perception.camera",
            '"on" needs a law that avoids obstacles (fmoa, olfati-saber, direct): '
            "capt flies open-loop lines",
        )
    scenario = FormationScenario(
        name, description, seed, ft, vt, gt, objective, lt, tuple(spheres), st, faults,
        perception, room,
    )  # fmt: skip
    _check_magnitudes(rd, scenario)
    try:
        slots = scenario.formation.spec(vt.count).slots()
    except FormationError as exc:
        raise ScenarioError(f"{source}: formation.{exc}") from None
    if gt.law != "capt":
        from flocking.algorithms.params import ParameterError
        from flocking.formation.guidance import formation_law
        from flocking.formation.slots import nearest_spacing

        try:
            formation_law(gt.law, nearest_spacing(slots), True, gt.params)
        except ParameterError as exc:
            raise rd.fail("guidance.params", str(exc)) from None
    _check_bodies(rd, scenario, slots)
    _check_nav(rd, scenario, slots)
    return scenario


def _check_nav(rd: TableReader, scenario: FormationScenario, slots: np.ndarray) -> None:
    """Refuse global guidance that cannot plan, before anything flies: a grid that would not
    fit in memory, or a slot in no free cell (within the guidance's clearance of a sphere)."""
    from flocking.formation.nav import nav_clearance, room_grid, slot_in_no_free_cell
    from flocking.formation.scenario_plan import mission_plan
    from flocking.scenarios.validate import physical_memory_bytes

    g = scenario.guidance
    if g.global_ == "off":
        return
    plan = mission_plan(scenario)
    grid = room_grid(
        np.vstack([np.asarray(scenario.vehicles.region), slots]), plan.obstacles, g.resolution,
        g.margin,
    )  # fmt: skip
    need = grid.memory_bytes() * (1 + len(slots) // 4)  # the graph, and one field per slot
    budget = physical_memory_bytes()
    if budget is not None and need > budget:
        raise rd.fail(
            "guidance.resolution",
            f"a grid of {grid.size:.3g} cells ({' x '.join(map(str, grid.shape))}) at "
            f"{grid.h:g} m needs about {need / 1e9:.3g} GB; this machine has "
            f"{budget / 1e9:.3g} GB (raise guidance.resolution)",
        )
    clear = nav_clearance(plan.body_radius, plan.law_params, plan.d_safe)
    bad = slot_in_no_free_cell(grid, slots, with_walls(plan.obstacles, plan.room), clear)
    if bad is not None:
        raise rd.fail(
            "guidance.global",
            f"slot {bad} at {np.round(slots[bad], 3).tolist()} is in no free cell of the "
            f"{grid.h:g} m grid (within {clear:.3g} m of a sphere, or of the room's floor or "
            "ceiling); move the sphere or lower guidance.resolution",
        )


#: bounds on the work of one run, checked before it starts (as ``flocking run`` does)
MAX_VEHICLES = 1000  # the assignment grows as n^3, the pair terms of the laws as n^2
MAX_PHYSICS_HZ = 100_000  # [Hz] the cascade's inner loop runs at 400 Hz: more is only work
MAX_STEPS = 10**10  # physics steps of one run (flocking run's limit)
MAX_LENGTH = 1e9  # [m] any length, coordinate or speed (flocking run's MAX_COORDINATE)
#: [bytes] per vehicle and recorded frame (positions, velocities, goals, estimates, attitude,
#: rotor speeds: 21 float64 and a flag), held twice while the frames are stacked
FRAME_BYTES = 2 * (21 * 8 + 1)
#: [bytes] per vehicle pair and guidance step (the laws' (n, n, 3) difference, distance and
#: weight arrays, a few of each)
PAIR_BYTES = 200


def run_memory_bytes(count: int, simulation: SimulationTable) -> float:
    """Estimated peak memory [bytes] of one formation run: the recorded frames
    (``duration * monitor_hz + 2`` of ``count * FRAME_BYTES``) and the pair terms
    (``count^2 * PAIR_BYTES``)."""
    frames = simulation.duration * simulation.monitor_hz + 2
    return frames * count * FRAME_BYTES + float(count) ** 2 * PAIR_BYTES


def _check_work(rd: TableReader, v: VehiclesTable, s: SimulationTable) -> None:
    """Refuse a run too large to finish or to fit: vehicles, physics rate, steps, memory."""
    from flocking.scenarios.validate import physical_memory_bytes

    if v.count > MAX_VEHICLES:
        raise rd.fail("vehicles.count", f"must be <= {MAX_VEHICLES}, got {v.count}")
    if s.physics_hz > MAX_PHYSICS_HZ:
        raise rd.fail("simulation.physics_hz", f"must be <= {MAX_PHYSICS_HZ}, got {s.physics_hz}")
    if s.monitor_hz > s.physics_hz:
        raise rd.fail("simulation.monitor_hz", f"must be <= physics_hz = {s.physics_hz}")
    if s.duration > MAX_LENGTH:
        raise rd.fail("simulation.duration", f"must be <= {MAX_LENGTH:.0e} s, got {s.duration:g}")
    steps = s.duration * s.physics_hz
    if steps > MAX_STEPS:
        raise rd.fail(
            "simulation.duration",
            f"{steps:.3g} physics steps at physics_hz = {s.physics_hz}; at most {MAX_STEPS:.0e}",
        )
    budget = physical_memory_bytes()
    need = run_memory_bytes(v.count, s)
    if budget is not None and need > budget:
        raise rd.fail(
            "vehicles.count",
            f"{v.count} vehicles over {s.duration:g} s recorded at monitor_hz = {s.monitor_hz} "
            f"need about {need / 1e9:.3g} GB; this machine has {budget / 1e9:.3g} GB (lower "
            "vehicles.count, simulation.duration or simulation.monitor_hz)",
        )


def _check_magnitudes(rd: TableReader, scenario: FormationScenario) -> None:
    """Refuse a length, coordinate or speed beyond :data:`MAX_LENGTH` (float64 steps of a
    centimetre are meaningless out there), naming its own key."""
    f, v, g = scenario.formation, scenario.vehicles, scenario.guidance
    values = [(f"formation.{k}", (getattr(f, k),)) for k in ("L", "H0", "H", "L1", "L2")]
    values += [("formation.centre", f.centre)]
    values += [("vehicles.region[0]", v.region[0]), ("vehicles.region[1]", v.region[1])]
    values += [("vehicles.min_separation", (v.min_separation,))]
    values += [("vehicles.velocity_noise", (v.velocity_noise,))]
    values += [(f"guidance.{k}", (getattr(g, k),)) for k in ("max_speed", "max_accel", "leash")]
    values += [("guidance.d_safe", (g.d_safe,)), ("guidance.lost_travel_cap", (g.lost_travel_cap,))]
    for k, (c, r) in enumerate(scenario.spheres):
        values += [(f"obstacles.spheres[{k}].center", c), (f"obstacles.spheres[{k}].radius", (r,))]
    for key, vec in values:
        if max(abs(float(x)) for x in vec) > MAX_LENGTH:
            raise rd.fail(key, f"beyond {MAX_LENGTH:.0e} (m or m/s), got {list(vec)}")


def _check_bodies(rd: TableReader, scenario: FormationScenario, slots: np.ndarray) -> None:
    """Starts, slots and obstacles against the vehicles' bodies (the preset's body radius
    ``R``) and the law's clearances (:mod:`flocking.formation.scenario_plan`): a slot the law
    can never reach, or a start where a body would overlap an obstacle or another body, is
    refused before the run."""
    from flocking.formation.scenario_plan import mission_plan, slot_clearance, slot_spacing

    v = scenario.vehicles
    plan = mission_plan(scenario)
    body = f"a {v.preset} body (radius {plan.body_radius:.3g} m)"
    if v.min_separation < 2.0 * plan.body_radius:
        raise rd.fail(
            "vehicles.min_separation",
            f"must be >= the body diameter {2.0 * plan.body_radius:.3g} m of {v.preset}, "
            f"got {v.min_separation:g}: bodies could start overlapping",
        )
    lo, hi = np.asarray(v.region[0]), np.asarray(v.region[1])
    need, why = slot_clearance(plan)
    for k, (c, r) in enumerate(scenario.spheres):
        c = np.asarray(c)
        if np.linalg.norm(np.clip(c, lo, hi) - c) < r + plan.body_radius:
            raise rd.fail(
                f"obstacles.spheres[{k}]",
                f"overlaps vehicles.region with {body}: a vehicle could start inside it",
            )
        gap = np.linalg.norm(slots - c, axis=1) - r
        i = int(gap.argmin())
        if gap[i] < need:
            raise rd.fail(
                f"obstacles.spheres[{k}]",
                f"slot {i} at {np.round(slots[i], 3).tolist()} is {gap[i]:.3g} m from its "
                f"surface; {scenario.guidance.law} can hold a vehicle no nearer than {need:.3g} "
                f"m ({why}): the formation could never be reached",
            )
    _check_room(rd, scenario, slots, plan.body_radius, need, why, body)
    if len(slots) > 1:
        spacing, why = slot_spacing(plan)
        d = np.linalg.norm(slots[:, None] - slots[None], axis=2) + np.diag(
            np.full(len(slots), np.inf)
        )
        i, j = np.unravel_index(int(d.argmin()), d.shape)
        if d[i, j] < spacing:
            raise rd.fail(
                "formation",
                f"slots {min(i, j)} and {max(i, j)} are {d[i, j]:.3g} m apart; "
                f"{scenario.guidance.law} needs {spacing:.3g} m ({why})",
            )


def _check_room(
    rd: TableReader,
    scenario: FormationScenario,
    slots: np.ndarray,
    body_radius: float,
    need: float,
    why: str,
    body: str,
) -> None:
    """With a room: no body may start through its floor or ceiling, and every slot must lie
    at least ``need`` (the clearance the guidance keeps, :func:`slot_clearance`) between
    them, or the formation could never be reached (as for a sphere)."""
    box = room_box(scenario.room)
    if box is None:
        return
    floor, ceiling = float(box[0][2]), float(box[1][2])
    lo, hi = scenario.vehicles.region[0][2], scenario.vehicles.region[1][2]
    if lo - body_radius < floor or hi + body_radius > ceiling:
        raise rd.fail(
            "vehicles.region",
            f"z {lo:g}-{hi:g} m with {body} reaches through the {scenario.room}'s floor "
            f"({floor:g} m) or ceiling ({ceiling:g} m)",
        )
    z = slots[:, 2]
    gap = np.minimum(z - floor, ceiling - z)
    i = int(gap.argmin())
    if gap[i] < need:
        raise rd.fail(
            "room.layout",
            f"slot {i} at {np.round(slots[i], 3).tolist()} is {gap[i]:.3g} m from the "
            f"{scenario.room}'s floor or ceiling; {scenario.guidance.law} can hold a vehicle no "
            f"nearer than {need:.3g} m ({why}): the formation could never be reached",
        )


def _faults(rd: TableReader, d: Any, count: int) -> FaultsTable:
    f = rd.table(d, "faults", {"on_loss", "lose"})
    on_loss = rd.string(f, "on_loss", "faults.on_loss", FaultsTable.on_loss, choices=ON_LOSS)
    raw = f.get("lose", [])
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise rd.fail("faults.lose", "must be an array of tables: [{vehicle = 2, at = 8.0}]")
    lose = []
    for k, x in enumerate(raw):
        path = f"faults.lose[{k}]"
        rd.table(x, path, {"vehicle", "at"})
        vehicle = rd.integer(x, "vehicle", f"{path}.vehicle", minimum=0)
        if vehicle >= count:
            raise rd.fail(f"{path}.vehicle", f"no vehicle {vehicle}: indices are 0..{count - 1}")
        if vehicle in (v for v, _ in lose):
            raise rd.fail(f"{path}.vehicle", f"vehicle {vehicle} is lost twice")
        lose.append((vehicle, rd.number(x, "at", f"{path}.at", nonneg=True)))
    return FaultsTable(on_loss, tuple(lose))


def _law_param_names() -> set[str]:
    from flocking.algorithms import all_param_names

    return all_param_names()
