"""Reference pages generated from the code, so that they cannot drift from it.

A Sphinx extension (``conf.py`` lists it) that writes Markdown pages into ``docs/generated/``
before Sphinx reads the sources:

- ``scenario-keys.md``, ``formation-keys.md``, ``mission-keys.md``: every key of the three file
  formats, from the schema dataclasses that the validators fill (name, type and default from
  the dataclass; unit and meaning from its numpydoc ``Attributes``; allowed values from the
  validator itself, asked with a value it must refuse);
- ``metrics.md``: the keys of ``metrics.json`` of a run and of a formation flight, from a tiny
  run of each, with the units and meanings of ``docs/_ext/metrics.toml``;
- ``builtins.md``: the built-in scenarios, formation scenarios and missions, listed from the
  package's builtin folders with their own ``description``;
- ``api/<module>.md``: one page per public module, over its ``__all__``.

``undocumented()`` lists the schema fields without an ``Attributes`` entry, and
``metric_gaps()`` the metric keys without a documented unit; both are checked by
``tests/docs`` and make the build fail (a missing entry would be a silent hole in the reference).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import re
import tomllib
import typing
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
DOCS = HERE.parent
OUT = DOCS / "generated"

#: the public modules, each with a generated API page (the package and its wings)
PUBLIC_MODULES = (
    "flocking",
    "flocking.base",
    "flocking.core",
    "flocking.model",
    "flocking.algorithms",
    "flocking.engine",
    "flocking.scenarios",
    "flocking.runs",
    "flocking.experiments",
    "flocking.localization",
    "flocking.quad",
    "flocking.perception",
    "flocking.formation",
    "flocking.mavlink",
    "flocking.gcs",
    "flocking.sitl",
)


# --------------------------------------------------------------------------- the schemas
@dataclasses.dataclass(frozen=True)
class Table:
    """One table of a file format: its TOML path, the dataclass behind it, keys to leave out."""

    path: str  # "" for the top level, "agents", "obstacles.spheres[]", ...
    cls: type
    skip: tuple[str, ...] = ()
    only: tuple[str, ...] = ()
    rename: tuple[tuple[str, str], ...] = ()  # (field, key) where the TOML key differs
    note: str = ""
    dim: int = 2  # components of the vectors of a probe


def _formats() -> dict[str, tuple[str, list[Table]]]:
    from flocking.algorithms import ALGORITHMS
    from flocking.formation import scenario as fs
    from flocking.gcs import mission_file as mf
    from flocking.perception import camera as pcam
    from flocking.perception import config as pc
    from flocking.scenarios import schema as ss

    params = []
    seen: set[type] = set()
    for entry in ALGORITHMS.values():
        if entry.params_class not in seen:
            seen.add(entry.params_class)
            params.append(entry.params_class)
    # the widest parameter class holds every name (FMOAParams extends OlfatiSaberParams)
    widest = max(params, key=lambda c: len(fields(c)))
    scenario = [
        Table("", ss.Scenario, only=("name", "description", "seed", "dim", "algorithm")),
        Table("agents", ss.AgentsSpec),
        Table("obstacles.spheres[]", ss.SphereSpec, note="circles in 2D, spheres in 3D"),
        Table("obstacles.walls[]", ss.WallSpec, note="hyperplanes"),
        Table("target", ss.TargetSpec, note="the gamma-agent; omit the table for free flocking"),
        Table(
            "params",
            widest,
            note="the law's parameters (names of the paper); `--set NAME=VALUE` sets "
            "`params.NAME`; a law ignores the names it does not use",
        ),
        Table("simulation", ss.SimulationSpec),
        Table("stop", ss.StopSpec, skip=("d", "r"), note="the settle rule (see Metrics)"),
        Table(
            "guidance",
            ss.GuidanceSpec,
            rename=(("global_", "global"),),
            note="global guidance around concave obstacles (flocking.navigation); needs a "
            "[target]; obstacles are grown by params.d_prime",
        ),
    ]
    formation = [
        Table("", fs.FormationScenario, only=("name", "description", "seed")),
        Table("formation", fs.FormationTable),
        Table("vehicles", fs.VehiclesTable),
        Table("guidance", fs.GuidanceTable, rename=(("global_", "global"),)),
        Table(
            "assignment",
            fs.FormationScenario,
            only=("assignment",),
            rename=(("assignment", "objective"),),
        ),  # fmt: skip
        Table("localization", fs.LocalizationTable),
        Table("obstacles.spheres[]", ss.SphereSpec, dim=3, note="spheres, in the room frame"),
        Table("simulation", fs.SimulationTable),
        Table("faults", fs.FaultsTable, note="simulation only: a mission file refuses it"),
        Table(
            "room",
            fs.FormationScenario,
            only=("room",),
            rename=(("room", "layout"),),
            note="the floor and ceiling the guidance keeps clear of",
        ),
        Table("perception", pc.PerceptionTable, skip=("spec",), note="cameras (issue 19)"),
        Table("perception", pcam.CameraSpec, note="the camera of every vehicle"),
    ]
    mission = [
        Table("vehicle[]", mf.VehicleEntry, note="one per vehicle; several may share a URL"),
        Table("station", mf.StationConfig),
    ]
    return {
        "scenario": ("flocking run, compare and sweep", scenario),
        "formation": ("flocking formation (and compare, sweep)", formation),
        "mission": ("flocking gcs", mission),
    }


def _attributes(cls: type) -> dict[str, tuple[str, str]]:
    """``name -> (type text, description)`` from the numpydoc Attributes of ``cls`` and bases."""
    from numpydoc.docscrape import NumpyDocString

    out: dict[str, tuple[str, str]] = {}
    for klass in reversed(cls.__mro__):
        doc = klass.__dict__.get("__doc__")
        if not doc or klass is object:
            continue
        for p in NumpyDocString(doc)["Attributes"]:
            for name in p.name.split(","):
                out[name.strip()] = (p.type.strip(), " ".join(p.desc).strip())
    return out


def _fields(table: Table) -> list[dataclasses.Field]:
    out = [f for f in fields(table.cls) if f.name not in table.skip]
    return [f for f in out if f.name in table.only] if table.only else out


def undocumented() -> list[str]:
    """``FORMAT: table.key`` for every schema field without an ``Attributes`` entry."""
    missing = []
    for fmt, (_, tables) in _formats().items():
        for table in tables:
            attrs = _attributes(table.cls)
            for f in _fields(table):
                if f.name not in attrs or not (attrs[f.name][0] or attrs[f.name][1]):
                    missing.append(f"{fmt}: {table.cls.__name__}.{f.name} ({_key(table, f)})")
    return missing


def _key(table: Table, f: dataclasses.Field) -> str:
    name = dict(table.rename).get(f.name, f.name)
    return f"{table.path}.{name}" if table.path else name


def _default_text(defaults: dict[str, Any], table: Table, f: dataclasses.Field) -> str:
    resolved = _lookup(defaults, _key(table, f)) if "[]" not in table.path else MISSING
    if resolved is not MISSING:
        derived = f.default is None
        return f"`{_toml(resolved)}`" + (" (derived)" if derived else "")
    return _default(f, table.cls)


def _default(f: dataclasses.Field, cls: type) -> str:
    if f.default is not MISSING:
        v = f.default
    elif f.default_factory is not MISSING:
        v = f.default_factory()
    else:
        return "required"
    if v is None:
        return "derived (see meaning)"
    return f"`{_toml(v)}`"


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + "}"
    return str(v)


# ------------------------------------------------------- allowed values, asked of the validator
def _validators() -> dict[str, Any]:
    from flocking.formation.scenario import formation_from_dict
    from flocking.gcs.mission_file import mission_from_dict
    from flocking.scenarios.schema import scenario_from_dict

    def mission(d: dict) -> Any:
        base = {"vehicle": [{"sysid": 1, "url": "udpin:127.0.0.1:14550"}]}
        vehicle = d.pop("vehicle", None)
        if vehicle is not None:
            base["vehicle"] = [{**base["vehicle"][0], **vehicle[0]}]
        return mission_from_dict({**base, **d}, "probe")

    return {
        "scenario": lambda d: scenario_from_dict(d, "probe"),
        "formation": lambda d: formation_from_dict(d, "probe"),
        "mission": mission,
    }


def _probe_dict(table: Table, name: str, value: Any) -> dict:
    leaf: Any = {name: value}
    if table.path == "obstacles.spheres[]" and name != "center":
        leaf = {"center": [1e6] * table.dim, **leaf}
    if table.path == "obstacles.spheres[]" and name != "radius":
        leaf = {"radius": 1.0, **leaf}
    if table.path == "obstacles.walls[]":
        leaf = {"point": [0.0, -1e6], "normal": [0.0, 1.0], **leaf}
    if table.path == "target" and name != "position":
        leaf = {"position": [100.0, 40.0], **leaf}
    if table.path == "guidance":
        return {"target": {"position": [100.0, 40.0]}, "guidance": leaf}
    if table.path == "faults" and name == "lose":
        return {"faults": {"lose": value}}
    if not table.path:
        return leaf
    d: Any = leaf
    for part in reversed(table.path.split(".")):
        d = {part.removesuffix("[]"): [d] if part.endswith("[]") else d}
    return d


def _refusal(validate: Any, d: dict, key: str) -> str | None:
    """The validator's own words when it refuses ``d`` because of ``key``, else None."""
    from flocking.base.errors import FlockingError

    try:
        validate(d)
    except FlockingError as exc:
        msg = str(exc).split(": ", 1)[1] if ": " in str(exc) else str(exc)
        where = key.replace("[]", "[0]")
        head, _, what = msg.partition(": ")
        name = key.rsplit(".", 1)[-1]
        if head == key.rsplit(".", 1)[0] and what.startswith(name + " "):
            what = what[len(name) + 1 :]  # a law's parameter: "params: d must be > 0"
        elif head not in (where, key):
            return None
        what = what.replace(repr("\x01?"), "the value")
        return what.split(", got")[0].split(" (allowed")[0]
    return None


def allowed(fmt: str, table: Table, f: dataclasses.Field) -> str:
    """What the validator accepts for one key, in its own words."""
    validate = _validators()[fmt]
    key = _key(table, f)
    name = dict(table.rename).get(f.name, f.name)
    kind = _kind(f, table.cls)
    if kind in ("str", "other"):
        why = _refusal(validate, _probe_dict(table, name, "\x01?"), key)
        return why or ("any string" if kind == "str" else "see meaning")
    if kind == "bool":
        return "true or false"
    if kind in ("float", "int"):
        rules = []
        for v in (-1.0, 0.0) if kind == "float" else (-1, 0):
            why = _refusal(validate, _probe_dict(table, name, v), key)
            if why:
                rules.append((v, why))
        if not rules:
            return "any finite number" if kind == "float" else "any integer"
        # the strictest refusal that names a bound is the rule; otherwise the last one
        return rules[-1][1]


def _kind(f: dataclasses.Field, cls: type) -> str:
    hints = typing.get_type_hints(cls)
    t = hints.get(f.name, f.type)
    if t == (float | None):
        return "float"
    if t is bool:
        return "bool"
    if t is int:
        return "int"
    if t is float:
        return "float"
    if t is str:
        return "str"
    return "other"


def _type_text(f: dataclasses.Field, cls: type, documented: str) -> str:
    text = documented.rsplit(", [", 1)[0].strip() if documented else ""
    if text.startswith("{"):
        return text
    kind = _kind(f, cls)
    if kind != "other":
        return {"float": "number", "int": "integer", "str": "string", "bool": "boolean"}[kind]
    if text in ("float", "float | None"):
        return "number"
    return text or "see meaning"


def _unit(documented: str) -> str:
    """The last ``[...]`` of a numpydoc type, ``float, [m/s]`` -> ``[m/s]``."""
    if documented.rstrip().endswith("]") and ", [" in documented:
        return "[" + documented.rsplit(", [", 1)[1].strip()
    return ""


def _md(text: str) -> str:
    """numpydoc/RST inline markup as Markdown: roles and double backticks as code."""
    text = re.sub(r":[a-z:]+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`").replace("|", "\\|").replace("\n", " ")


def _resolved_defaults(fmt: str) -> dict[str, Any]:
    """The TOML-shaped defaults the validator fills into a minimal file (one source)."""
    from flocking.formation.scenario import formation_from_dict
    from flocking.scenarios.schema import scenario_from_dict

    if fmt == "scenario":
        return scenario_from_dict({}, "defaults").to_dict()
    if fmt == "formation":
        return formation_from_dict({}, "defaults").to_dict()
    return {}


def _lookup(tree: dict[str, Any], key: str) -> Any:
    d: Any = tree
    for part in key.split("."):
        if not isinstance(d, dict) or part not in d:
            return MISSING
        d = d[part]
    return d


def keys_page(fmt: str) -> str:
    """The Markdown reference of one file format."""
    title, tables = _formats()[fmt]
    lines = [
        "<!-- generated by docs/_ext/flocking_reference.py from the code: do not edit -->\n",
        f"Read by `{title}`. Type and default come from the dataclass the validator fills, "
        "unit and meaning from its numpydoc `Attributes`, the allowed values from the "
        "validator's own refusal. `[]` marks an array of tables (`[[...]]` in TOML).\n",
    ]
    defaults = _resolved_defaults(fmt)
    for table in tables:
        attrs = _attributes(table.cls)
        where = f"{table.cls.__module__}.{table.cls.__name__}"
        head = f"`[{table.path}]`" if table.path else "top level"
        lines.append(f"\n## {head}\n")
        lines.append(f"From `{where}`. {table.note}\n".rstrip() + "\n")
        lines.append("| key | type | unit | default | allowed | meaning |")
        lines.append("| --- | --- | --- | --- | --- | --- |")
        for f in _fields(table):
            typ, desc = attrs.get(f.name, ("", ""))
            row = [
                f"`{_key(table, f)}`",
                _md(_type_text(f, table.cls, typ)),
                _md(_unit(typ)),
                _md(_default_text(defaults, table, f)),
                _md(allowed(fmt, table, f)),
                _md(desc),
            ]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------- metrics
def _metrics_doc() -> dict[str, dict[str, dict[str, str]]]:
    return tomllib.loads((HERE / "metrics.toml").read_text())


def run_metrics() -> dict[str, set[str]]:
    """The keys of ``metrics.json`` of a tiny flocking run and a tiny formation flight."""
    from flocking.formation.builtin_scenarios import load_formation
    from flocking.formation.run import run_formation
    from flocking.runs.runner import run_scenario
    from flocking.scenarios import load_scenario

    sc = load_scenario(
        "paper", ["agents.count=6", "simulation.duration=0.2", "agents.region=[[0,0],[20,20]]"]
    )
    from flocking.runs.io import run_metadata

    flock = set(run_scenario(sc).metrics) | set(run_metadata())
    fsc = load_formation("formation-same-height", ["simulation.duration=0.2"])
    formation = set(run_formation(fsc).metrics)
    return {"run": flock, "formation": formation}


def metric_gaps(keys: dict[str, set[str]] | None = None) -> list[str]:
    """Metric keys a run writes without a documented unit, and documented keys no run writes."""
    keys = run_metrics() if keys is None else keys
    doc = _metrics_doc()
    gaps = []
    for kind, written in keys.items():
        documented = set(doc[kind])
        gaps += [f"{kind}: {k} is written but not documented" for k in sorted(written - documented)]
        optional = {k for k, v in doc[kind].items() if v.get("when")}
        gaps += [
            f"{kind}: {k} is documented but not written"
            for k in sorted(documented - written - optional)
        ]
    return gaps


def metrics_page(keys: dict[str, set[str]]) -> str:
    doc = _metrics_doc()
    lines = [
        "<!-- generated by docs/_ext/flocking_reference.py: do not edit -->\n",
        "The keys below are those a tiny run of each kind wrote when these pages were built "
        "(so a key the code adds or drops shows here, and `tests/docs` fails until it is "
        "documented in `docs/_ext/metrics.toml`). NaN is written as `null`.\n",
    ]
    titles = {
        "run": "`flocking run` (and every `runs.jsonl` row)",
        "formation": "`flocking formation` and `flocking gcs`",
    }
    for kind in ("run", "formation"):
        lines.append(f"\n## {titles[kind]}\n")
        lines.append("| key | unit | meaning |")
        lines.append("| --- | --- | --- |")
        for k, v in sorted(doc[kind].items()):
            if k not in keys[kind] and not v.get("when"):
                continue
            meaning = v["meaning"] + (f" (only {v['when']})" if v.get("when") else "")
            lines.append(f"| `{k}` | {v.get('unit', '')} | {meaning} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------- builtins
def builtins_page() -> str:
    from flocking.formation.builtin_scenarios import builtin_formations
    from flocking.gcs.mission_file import builtin_missions
    from flocking.scenarios import builtin_names

    lines = ["<!-- generated by docs/_ext/flocking_reference.py from the builtin folders -->\n"]
    groups = (
        ("Scenarios (`flocking run NAME`, `flocking scenarios NAME`)", "flocking.scenarios",
         builtin_names()),
        ("Formation scenarios (`flocking formation NAME`, `flocking formation --list`)",
         "flocking.formation", builtin_formations()),
        ("Missions (`flocking gcs NAME`, `flocking gcs --list`)", "flocking.gcs",
         builtin_missions()),
    )  # fmt: skip
    from importlib import resources

    for title, package, names in groups:
        lines.append(f"\n## {title}\n")
        lines.append("| name | description |")
        lines.append("| --- | --- |")
        for name in names:
            ref = resources.files(package) / "builtin" / f"{name}.toml"
            raw = tomllib.loads(ref.read_text())
            desc = " ".join(str(raw.get("description", "")).split()).replace("|", "\\|")
            lines.append(f"| `{name}` | {desc} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ API
def api_page(module: str) -> str:
    mod = importlib.import_module(module)
    names = list(getattr(mod, "__all__", []))
    title = f"`{module}`"
    lines = [f"# {title}\n", "```{eval-rst}", f".. automodule:: {module}", "   :no-members:", ""]
    if names:
        lines += [".. autosummary::", ""]
        lines += [f"   {n}" for n in names if not n.startswith("__")]
        lines.append("")
    for n in names:
        if n.startswith("__"):
            continue
        obj = getattr(mod, n)
        home = _home(obj)
        if module == "flocking" or (home and home != module and home in PUBLIC_MODULES):
            continue  # documented on its home module's page (the autosummary above links it)
        if isinstance(obj, type):
            lines += [f".. autoclass:: {module}.{n}", "   :members:", ""]
        elif callable(obj):
            lines += [f".. autofunction:: {module}.{n}", ""]
        else:
            lines += [f".. autodata:: {module}.{n}", "   :no-value:", ""]
    lines.append("```")
    return "\n".join(lines) + "\n"


def _home(obj: Any) -> str | None:
    """The public module that documents ``obj``: the first of PUBLIC_MODULES (from the most
    specific) whose ``__all__`` holds it."""
    found = None
    for module in PUBLIC_MODULES[1:]:
        mod = importlib.import_module(module)
        for n in getattr(mod, "__all__", []):
            if n.startswith("__"):
                continue
            try:
                if getattr(mod, n) is obj:
                    found = found or module
            except AttributeError:
                continue
    return found


# -------------------------------------------------------------------------------- floors
def floors_page() -> str:
    """The floor table of the import rule, read from the test that enforces it."""
    import ast

    test = DOCS.parent / "tests" / "layout" / "test_import_floors.py"
    tree = ast.parse(test.read_text())
    floors: dict[str, int] = {}
    apart: set = set()
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign):
            target = node.target if isinstance(node, ast.AnnAssign) else node.targets[0]
            if isinstance(target, ast.Name) and target.id == "FLOORS":
                floors = ast.literal_eval(node.value)
            if isinstance(target, ast.Name) and target.id == "APART":
                apart = ast.literal_eval(node.value)
    src = DOCS.parent / "src" / "flocking"
    lines = [
        "<!-- generated from tests/layout/test_import_floors.py: do not edit -->\n",
        "| floor | rooms | in the source tree |",
        "| ---: | --- | --- |",
    ]
    for level in sorted(set(floors.values())):
        rooms = [r for r, v in floors.items() if v == level]
        here = [r for r in rooms if (src / r).is_dir() or (src / f"{r}.py").exists()]
        lines.append(
            f"| {level} | {', '.join(f'`{r}`' for r in rooms)} | "
            f"{', '.join(f'`{r}`' for r in here) or '(planned)'} |"
        )
    pairs = sorted({tuple(sorted(p)) for p in apart})
    lines.append("")
    lines.append(
        "Rooms on one floor may import each other, without a circle; these never import each "
        "other at all: " + ", ".join(f"`{a}` and `{b}`" for a, b in pairs) + "."
    )
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ optional pages
#: pages other wings add; in the toctree only once they exist (their results pages are picked
#: up by the results toctree's glob)
OPTIONAL_PAGES = ("ardupilot", "perception")


def optional_pages() -> str:
    here = [name for name in OPTIONAL_PAGES if (DOCS / f"{name}.md").exists()]
    if not here:
        return "<!-- no optional pages yet: docs/ardupilot.md, docs/perception.md -->\n"
    return "```{toctree}\n:maxdepth: 1\n:caption: Wings\n\n" + "\n".join(here) + "\n```\n"


# ------------------------------------------------------------------------------- writing
def write_all(out: Path = OUT) -> list[Path]:
    """Write every generated page; raise if a schema field or a metric is undocumented."""
    gaps = undocumented()
    keys = run_metrics()
    gaps += metric_gaps(keys)
    if gaps:
        raise RuntimeError("undocumented reference entries:\n  " + "\n  ".join(gaps))
    pages = {
        "scenario-keys.md": keys_page("scenario"),
        "formation-keys.md": keys_page("formation"),
        "mission-keys.md": keys_page("mission"),
        "metrics.md": metrics_page(keys),
        "builtins.md": builtins_page(),
        "floors.md": floors_page(),
    }
    pages["optional-pages.md"] = optional_pages()
    for module in PUBLIC_MODULES:
        pages[f"../api/generated/{module}.md"] = api_page(module)
    written = []
    for rel, text in pages.items():
        path = (out / rel).resolve()
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text() != text:  # keep mtimes: no needless rebuild
            path.write_text(text)
        written.append(path)
    return written


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", lambda app: write_all())
    return {"parallel_read_safe": True, "version": "1"}
