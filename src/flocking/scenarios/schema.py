"""The scenario: a validated, fully resolved description of one run (what the TOML file says).

Every field has its default filled in, so that writing a scenario back out and reading it again
gives the same run bit for bit.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from flocking.algorithms import ALGORITHMS, all_param_names, make_params
from flocking.algorithms.params import ParameterError
from flocking.base.errors import FlockingError
from flocking.engine.plant import INTEGRATORS
from flocking.engine.safety import SAFETY_MODES
from flocking.engine.simulation import SimConfig
from flocking.model.settle import SettleRule


class ScenarioError(FlockingError):
    """A scenario that cannot be run: the message names the source, the key and what is wrong."""


DISTRIBUTIONS = ("uniform", "grid")
STRING_PARAMS = ("magnitude", "stall", "beta")


@dataclass(frozen=True)
class AgentsSpec:
    """How the agents start.

    Attributes
    ----------
    count : int
    region : (lower corner, upper corner), each (dim,) list, [m]
    distribution : {"uniform", "grid"}
        Uniform at random (with ``min_separation``), or on a square grid filling the region.
    min_separation : float, [m]
        Uniform placement redraws agents closer than this to another (0 disables it).
    velocity : (dim,) list, [m/s]
        Common initial velocity.
    velocity_jitter : float, [m/s]
        Each velocity component gets ``uniform(-j, j)`` added.
    """

    count: int = 100
    region: tuple[tuple[float, ...], tuple[float, ...]] = ((0.0, 0.0), (80.0, 80.0))
    distribution: str = "uniform"
    min_separation: float = 3.0
    velocity: tuple[float, ...] = (0.0, 0.0)
    velocity_jitter: float = 0.0


@dataclass(frozen=True)
class SphereSpec:
    """One ``[[obstacles.spheres]]``: a circle in 2D, a sphere in 3D.

    Attributes
    ----------
    center : (dim,) list, [m]
    radius : float, [m]
    """

    center: tuple[float, ...]
    radius: float


@dataclass(frozen=True)
class WallSpec:
    """One ``[[obstacles.walls]]``: a hyperplane.

    Attributes
    ----------
    point : (dim,) list, [m]
        A point of the wall.
    normal : (dim,) list
        Points into the free side (any non-zero length).
    """

    point: tuple[float, ...]
    normal: tuple[float, ...]


@dataclass(frozen=True)
class TargetSpec:
    """``[target]``: the gamma-agent (the destination), ``q_r(t) = position + velocity t``.

    Attributes
    ----------
    position : (dim,) list, [m]
    velocity : (dim,) list, [m/s]
        Non-zero for a moving destination.
    """

    position: tuple[float, ...]
    velocity: tuple[float, ...]


@dataclass(frozen=True)
class SimulationSpec:
    """The ``[simulation]`` table: the loop's settings, with :class:`SimConfig`'s defaults (one
    source, so a scenario file and an API call with the same inputs give the same run).

    Attributes
    ----------
    dt : float, [s]
        Integration step.
    duration : float, [s]
        Longest simulated time.
    record_every : int
        One recorded frame every this many steps.
    max_speed : float, [m/s]
        Speed cap; 0: none.
    max_accel : float, [m/s^2]
        Actuator limit on ``||p+ - p|| / dt``; 0: none (the safety layer may exceed it to brake).
    integrator : {"implicit-damping", "explicit"}
        The velocity stiffness of the law taken implicitly (stable at any neighbour count), or
        explicit Euler (the loop before 0.2).
    safety : {"on", "off"}
        The barrier filter keeping every pair ``d_safe`` apart; "off": the literal laws.
    d_safe : float, [m]
        Smallest distance between two agents (``d_safe / 2`` to an obstacle's surface).
    """

    dt: float = SimConfig.dt
    duration: float = SimConfig.duration
    record_every: int = SimConfig.record_every
    max_speed: float = 0.0  # 0 = no cap (SimConfig.max_speed = None)
    max_accel: float = 0.0  # 0 = no cap (SimConfig.max_accel = None)
    integrator: str = SimConfig.integrator
    safety: str = SimConfig.safety
    d_safe: float = SimConfig.d_safe


@dataclass(frozen=True)
class StopSpec(SettleRule):
    """The ``[stop]`` table: the settle rule itself (:class:`~flocking.model.settle.SettleRule`,
    whose
    ``d`` and ``r`` come from the law's parameters) and whether a settled run ends early.

    ``delta_d`` and ``delta_v`` default to ``params.delta_d`` / ``params.delta_v`` when the
    scenario sets those (FMOA's formed tolerances), so ``--set delta_d=2`` moves FMOA's formed
    test and the settle test together; an explicit ``stop.delta_d`` wins.

    Attributes
    ----------
    when_settled : bool
        End the run once it has settled.
    """

    when_settled: bool = True

    @property
    def rule(self) -> SettleRule:
        """The settle rule alone."""
        return SettleRule(**{f.name: getattr(self, f.name) for f in fields(SettleRule)})


GUIDANCE_MODES = ("off", "carrot", "per-agent")


@dataclass(frozen=True)
class GuidanceSpec:
    """The ``[guidance]`` table: global guidance around concave obstacles (``flocking.navigation``).

    Attributes
    ----------
    global_ : {"off", "carrot", "per-agent"}
        The TOML key ``global``. "off": the law's own gamma term steers to the destination;
        "carrot": one navigation target on the planned path, leading the rearmost agent;
        "per-agent": each agent steers at the farthest point of its own path in line of
        sight (the destination once that is in sight).
    resolution : float, [m]
        Cell side of the planning grid, > 0.
    margin : float, [m]
        The grid covers the start region, the obstacles and the destination plus this much.
    lookahead : float, [m]
        How far along the path the carrot leads the rearmost agent.
    replan_period : float, [s]
        Re-plan interval for a moving destination.
    """

    global_: str = "off"
    resolution: float = 1.0
    margin: float = 30.0
    lookahead: float = 20.0
    replan_period: float = 1.0

    @property
    def on(self) -> bool:
        """Whether guidance is on."""
        return self.global_ != "off"

    def to_dict(self) -> dict[str, Any]:
        """The TOML table (``global`` for ``global_``)."""
        d = asdict(self)
        d["global"] = d.pop("global_")
        return {"global": d.pop("global"), **d}


GUIDANCE_KEYS = {"global"} | {f.name for f in fields(GuidanceSpec) if f.name != "global_"}


STOP_KEYS = ("when_settled",) + tuple(
    f.name for f in fields(SettleRule) if f.name not in ("d", "r")
)


@dataclass(frozen=True)
class Scenario:
    """A complete, resolved scenario (docs: reference, scenario keys, for the TOML form).

    Attributes
    ----------
    name : str
    description : str
        What the layout tests.
    seed : int
        Seeds the initial placement (a ``numpy.random.Generator``).
    dim : {2, 3}
        Dimension of space (3D: spheres, and FMOA in the plane of ``d_q`` and ``p``).
    algorithm : str
        A name of :data:`flocking.algorithms.ALGORITHMS`.
    agents, spheres, walls, target, params, simulation, stop, guidance
        The tables of the file.
    """

    name: str
    description: str
    seed: int
    dim: int
    algorithm: str
    agents: AgentsSpec
    spheres: tuple[SphereSpec, ...]
    walls: tuple[WallSpec, ...]
    target: TargetSpec | None
    params: dict[str, Any] = field(default_factory=dict)
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    stop: StopSpec = field(default_factory=StopSpec)
    guidance: GuidanceSpec = field(default_factory=GuidanceSpec)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped dictionary of this scenario (every default present)."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "seed": self.seed,
            "dim": self.dim,
            "algorithm": self.algorithm,
            "agents": _listify(asdict(self.agents)),
            "obstacles": {
                "spheres": [_listify(asdict(s)) for s in self.spheres],
                "walls": [_listify(asdict(w)) for w in self.walls],
            },
        }
        if self.target is not None:
            out["target"] = _listify(asdict(self.target))
        out["params"] = dict(self.params)
        out["simulation"] = asdict(self.simulation)
        stop = asdict(self.stop)
        out["stop"] = {k: stop[k] for k in STOP_KEYS}
        if self.guidance != GuidanceSpec():  # absent when default: old files' dicts unchanged
            out["guidance"] = self.guidance.to_dict()
        return out


def _listify(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _listify(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_listify(v) for v in x]
    return x


#: a TOML bare key: printed as it is; any other key is printed with ``repr``
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


class TableReader:
    """Walks a TOML dictionary, checking types and refusing unknown keys."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, what: str) -> ScenarioError:
        """The :class:`ScenarioError` for ``key``: ``"<source>: <key>: <what>"``.

        Parameters
        ----------
        key : str
            Dotted path of the offending key.
        what : str
            What is wrong, with the allowed range.
        """
        return ScenarioError(f"{self.source}: {key}: {what}")

    def table(self, d: Any, key: str, allowed: set[str]) -> dict[str, Any]:
        """Check that ``d`` is a table whose keys are all in ``allowed``; return it.

        Parameters
        ----------
        d : Any
            The value read at ``key``.
        key : str
            Its dotted path ("" for the top level).
        allowed : set of str

        Raises
        ------
        ScenarioError
            When ``d`` is not a table, or has a key not in ``allowed``.
        """
        if not isinstance(d, dict):
            raise self.fail(key, f"must be a table, got {type(d).__name__}")
        for k in d:
            if k not in allowed:
                name = (
                    k if _BARE_KEY.fullmatch(k) else repr(k)
                )  # a key with a newline stays one line
                full = f"{key}.{name}" if key else name
                raise self.fail(full, f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return d

    def default(self, path: str, default: Any) -> Any:
        """The value of the absent key ``path``: ``default``, or an error when that is ``...``."""
        if default is ...:
            raise self.fail(path, "missing value")
        return default

    def number(
        self, d: dict, key: str, path: str, default: Any = ..., *, positive=False, nonneg=False
    ) -> float:
        """The number at ``d[key]`` as a float, or ``default`` when the key is absent.

        Parameters
        ----------
        d : dict
            The table.
        key : str
        path : str
            Dotted path of the key, for the error message.
        default : float or Ellipsis
            ``...`` makes the key required.
        positive, nonneg : bool
            Require ``> 0``, ``>= 0``.

        Raises
        ------
        ScenarioError
            Not a number (booleans are refused), not finite, or out of range.
        """
        if key not in d:
            return self.default(path, default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(path, f"must be a number, got {type(v).__name__} {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(path, f"must be finite, got {v}")
        if positive and v <= 0:
            raise self.fail(path, f"must be > 0, got {v:g}")
        if nonneg and v < 0:
            raise self.fail(path, f"must be >= 0, got {v:g}")
        return v

    def integer(self, d: dict, key: str, path: str, default: Any = ..., *, minimum=None) -> int:
        """The integer at ``d[key]``, or ``default`` when the key is absent.

        ``path`` names the key in errors; ``default = ...`` makes it required; ``minimum`` is the
        smallest value allowed (booleans are refused).
        """
        if key not in d:
            return self.default(path, default)
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(path, f"must be an integer, got {type(v).__name__} {v!r}")
        if minimum is not None and v < minimum:
            raise self.fail(path, f"must be >= {minimum}, got {v}")
        return v

    def string(self, d: dict, key: str, path: str, default: Any = ..., choices=None) -> str:
        """The string at ``d[key]``, or ``default`` when the key is absent.

        ``path`` names the key in errors; ``default = ...`` makes it required; ``choices``, when
        given, lists the values allowed.
        """
        if key not in d:
            return self.default(path, default)
        v = d[key]
        if not isinstance(v, str):
            raise self.fail(path, f"must be a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(path, f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def boolean(self, d: dict, key: str, path: str, default: Any = ...) -> bool:
        """The boolean at ``d[key]``, or ``default`` when the key is absent (``...``: required)."""
        if key not in d:
            return self.default(path, default)
        v = d[key]
        if not isinstance(v, bool):
            raise self.fail(path, f"must be true or false, got {v!r}")
        return v

    def vector(self, d: dict, key: str, path: str, dim: int, default: Any = ...) -> tuple:
        """The list of ``dim`` finite numbers at ``d[key]`` as a tuple of floats, or ``default``.

        ``path`` names the key in errors (``path[c]`` for a bad component); ``default = ...`` makes
        the key required.
        """
        if key not in d:
            return self.default(path, default)
        v = d[key]
        if not isinstance(v, list) or len(v) != dim:
            raise self.fail(path, f"must be a list of {dim} numbers, got {v!r}")
        out = []
        for c, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise self.fail(f"{path}[{c}]", f"must be a number, got {x!r}")
            if not math.isfinite(x):
                raise self.fail(f"{path}[{c}]", f"must be finite, got {x}")
            out.append(float(x))
        return tuple(out)


TOP_KEYS = {
    "name",
    "description",
    "seed",
    "dim",
    "algorithm",
    "agents",
    "obstacles",
    "target",
    "params",
    "simulation",
    "stop",
    "guidance",
}


def scenario_from_dict(d: dict[str, Any], source: str) -> Scenario:
    """Validate a TOML dictionary and return the resolved :class:`Scenario`.

    Raises
    ------
    ScenarioError
        With a one-line message ``SOURCE: KEY: what is wrong``.
    """
    rd = TableReader(source)
    rd.table(d, "", TOP_KEYS)
    name = rd.string(d, "name", "name", "unnamed")
    description = rd.string(d, "description", "description", "")
    seed = rd.integer(d, "seed", "seed", 0, minimum=0)
    dim = rd.integer(d, "dim", "dim", 2)
    if dim not in (2, 3):
        raise rd.fail("dim", f"must be 2 or 3, got {dim}")
    algorithm = rd.string(d, "algorithm", "algorithm", "fmoa", choices=tuple(ALGORITHMS))

    a = rd.table(d.get("agents", {}), "agents", {f.name for f in fields(AgentsSpec)})
    default_agents = AgentsSpec()
    lo_default = (0.0,) * dim
    hi_default = (80.0,) * dim
    region = a.get("region", [list(lo_default), list(hi_default)])
    if not isinstance(region, list) or len(region) != 2:
        raise rd.fail("agents.region", f"must be [[lower corner], [upper corner]], got {region!r}")
    lo = rd.vector({"v": region[0]}, "v", "agents.region[0]", dim)
    hi = rd.vector({"v": region[1]}, "v", "agents.region[1]", dim)
    if any(h <= l for l, h in zip(lo, hi, strict=True)):
        raise rd.fail("agents.region", f"upper corner {list(hi)} must exceed lower {list(lo)}")
    agents = AgentsSpec(
        count=rd.integer(a, "count", "agents.count", default_agents.count, minimum=1),
        region=(lo, hi),
        distribution=rd.string(
            a, "distribution", "agents.distribution", "uniform", choices=DISTRIBUTIONS
        ),
        min_separation=rd.number(
            a, "min_separation", "agents.min_separation", default_agents.min_separation, nonneg=True
        ),
        velocity=rd.vector(a, "velocity", "agents.velocity", dim, (0.0,) * dim),
        velocity_jitter=rd.number(a, "velocity_jitter", "agents.velocity_jitter", 0.0, nonneg=True),
    )

    o = rd.table(d.get("obstacles", {}), "obstacles", {"spheres", "walls"})
    spheres = []
    for k, s in enumerate(_array_of_tables(rd, o, "spheres", "obstacles.spheres")):
        path = f"obstacles.spheres[{k}]"
        rd.table(s, path, {"center", "radius"})
        spheres.append(
            SphereSpec(
                rd.vector(s, "center", f"{path}.center", dim),
                rd.number(s, "radius", f"{path}.radius", positive=True),
            )
        )
    walls = []
    for k, w in enumerate(_array_of_tables(rd, o, "walls", "obstacles.walls")):
        path = f"obstacles.walls[{k}]"
        rd.table(w, path, {"point", "normal"})
        normal = rd.vector(w, "normal", f"{path}.normal", dim)
        if math.hypot(*normal) == 0:
            raise rd.fail(f"{path}.normal", "must not be the zero vector")
        walls.append(WallSpec(rd.vector(w, "point", f"{path}.point", dim), normal))

    target = None
    if "target" in d:
        t = rd.table(d["target"], "target", {"position", "velocity"})
        target = TargetSpec(
            rd.vector(t, "position", "target.position", dim),
            rd.vector(t, "velocity", "target.velocity", dim, (0.0,) * dim),
        )

    p = rd.table(d.get("params", {}), "params", all_param_names())
    p = {
        k: rd.string(p, k, f"params.{k}") if k in STRING_PARAMS else rd.number(p, k, f"params.{k}")
        for k in p
    }
    try:
        resolved = make_params(algorithm, p)
    except ParameterError as exc:
        raise rd.fail("params", str(exc)) from None
    params = {f.name: getattr(resolved, f.name) for f in fields(resolved)}

    s = rd.table(d.get("simulation", {}), "simulation", {f.name for f in fields(SimulationSpec)})
    sim_default = SimulationSpec()
    simulation = SimulationSpec(
        dt=rd.number(s, "dt", "simulation.dt", sim_default.dt, positive=True),
        duration=rd.number(
            s, "duration", "simulation.duration", sim_default.duration, positive=True
        ),
        record_every=rd.integer(
            s, "record_every", "simulation.record_every", sim_default.record_every, minimum=1
        ),
        max_speed=rd.number(s, "max_speed", "simulation.max_speed", 0.0, nonneg=True),
        max_accel=rd.number(s, "max_accel", "simulation.max_accel", 0.0, nonneg=True),
        integrator=rd.string(
            s, "integrator", "simulation.integrator", sim_default.integrator, choices=INTEGRATORS
        ),
        safety=rd.string(
            s, "safety", "simulation.safety", sim_default.safety, choices=SAFETY_MODES
        ),
        d_safe=rd.number(s, "d_safe", "simulation.d_safe", sim_default.d_safe, positive=True),
    )
    st = rd.table(d.get("stop", {}), "stop", set(STOP_KEYS))
    sd = StopSpec()
    # the formed tolerances: one source, the law's params when given there
    tol_default = {k: p.get(k, getattr(sd, k)) for k in ("delta_d", "delta_v")}
    stop = StopSpec(
        d=float(params["d"]),
        r=float(params["r"]),
        when_settled=rd.boolean(st, "when_settled", "stop.when_settled", sd.when_settled),
        **{
            k: rd.number(st, k, f"stop.{k}", tol_default.get(k, getattr(sd, k)), positive=True)
            for k in STOP_KEYS
            if k != "when_settled"
        },
    )
    g = rd.table(d.get("guidance", {}), "guidance", GUIDANCE_KEYS)
    gd = GuidanceSpec()
    guidance = GuidanceSpec(
        global_=rd.string(g, "global", "guidance.global", gd.global_, choices=GUIDANCE_MODES),
        **{
            k: rd.number(g, k, f"guidance.{k}", getattr(gd, k), nonneg=k in _NONNEG_GUIDANCE,
                         positive=k not in _NONNEG_GUIDANCE)
            for k in GUIDANCE_KEYS - {"global"}
        },
    )  # fmt: skip
    if guidance.on and target is None:
        raise rd.fail("guidance.global", f"{guidance.global_!r} needs a [target] to go to")
    return Scenario(
        name=name,
        description=description,
        seed=seed,
        dim=dim,
        algorithm=algorithm,
        agents=agents,
        spheres=tuple(spheres),
        walls=tuple(walls),
        target=target,
        params=params,
        simulation=simulation,
        stop=stop,
        guidance=guidance,
    )


_NONNEG_GUIDANCE = {"margin"}


def _array_of_tables(rd: TableReader, d: dict, key: str, path: str) -> list[dict]:
    v = d.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise rd.fail(path, "must be an array of tables ([[...]])")
    return v
