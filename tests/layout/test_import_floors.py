"""The import rule of ``docs/design/layout.md``: a module imports only from its own floor or a
lower one, never in a circle, and ``gcs`` (the station) and ``sitl`` (the simulated vehicles)
never import each other. Checked statically over every import in ``src/flocking``, lazy ones
inside functions included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from flocking.base.moved import MOVED

SRC = Path(__file__).resolve().parents[2] / "src" / "flocking"

#: floor of each top-level room, from the ground up; rooms on one floor may import each other
#: only without a circle
FLOORS = {
    "base": 0,
    "core": 1,
    "model": 2,
    "algorithms": 3,
    "engine": 4,
    "scenarios": 5,
    "runs": 6,
    "experiments": 7,
    "localization": 7,
    "quad": 7,
    "perception": 8,
    "navigation": 8,
    "formation": 9,
    "mavlink": 10,
    "gcs": 11,
    "sitl": 11,
    "ui": 12,
    "demo": 13,
    "cli": 13,
    "__init__": 14,
}
#: pairs of rooms on one floor that must not import each other at all
APART = {("gcs", "sitl"), ("sitl", "gcs")}


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    mod = _module_name(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "flocking")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != "flocking":
                continue
            out.add(name)
            # ``from flocking.x import y`` may import the submodule ``flocking.x.y``
            for a in node.names:
                if (
                    (SRC.parent / (name + "." + a.name).replace(".", "/"))
                    .with_suffix(".py")
                    .exists()
                ):
                    out.add(f"{name}.{a.name}")
    return out


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _graph() -> dict[str, set[str]]:
    return {
        _module_name(p): _imports(p) - {_module_name(p)}
        for p in SRC.rglob("*.py")
        if "__pycache__" not in p.parts and _module_name(p) not in MOVED  # old paths' shims
    }


def test_every_room_has_a_floor():
    rooms = {_room(m) for m in _graph()}
    assert rooms <= set(FLOORS), f"rooms without a floor: {sorted(rooms - set(FLOORS))}"


def test_no_import_from_a_lower_floor_to_a_higher_one():
    bad = []
    for mod, deps in _graph().items():
        here = _room(mod)
        for dep in deps:
            there = _room(dep)
            if dep == "flocking" and here != "__init__":
                bad.append(f"{mod} -> {dep} (the public API is the top floor)")
            elif FLOORS.get(there, 99) > FLOORS[here] or (here, there) in APART:
                bad.append(f"{mod} ({here}) -> {dep} ({there})")
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One circle of the graph, or None (depth-first search, white/grey/black)."""
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        colour[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d not in graph:
                continue
            if colour.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d not in colour and (found := visit(d)):
                return found
        stack.pop()
        colour[m] = 2
        return None

    for m in sorted(graph):
        if m not in colour and (found := visit(m)):
            return found
    return None


def test_no_import_circle():
    graph = _graph()
    # a package's __init__ re-exporting its modules is not a circle of code
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    found = _cycle(graph)
    assert found is None, "import circle: " + " -> ".join(found)


@pytest.mark.parametrize(
    "module, dep",
    [
        ("flocking.core.x", "flocking.engine.simulation"),
        ("flocking.gcs.x", "flocking.sitl.quad_plant"),
    ],
)
def test_the_rule_catches_an_upward_import(module, dep):
    here, there = _room(module), _room(dep)
    assert FLOORS[there] > FLOORS[here] or (here, there) in APART


def test_the_circle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) is not None
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
