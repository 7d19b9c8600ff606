"""Mechanical renames of issue 17.4 (names that mean one thing each), as run on the branch
`names`; run it again from the repository root on a branch that still has the old names
(``python scripts/rename_17_4.py``: it prints the files it changed). The module moves
themselves were ``git mv`` (sitl/plant.py -> quad/vehicle_plant.py, sitl/params.py ->
sitl/param_store.py, formation/sim_fleet.py -> formation/model_fleet.py)."""

import pathlib
import re

ROOTS = ["src", "tests", "benchmarks", "docs", "README.md"]
# (regex, replacement, file filter or None)
RULES = [
    # the vehicle-plant protocol, the point-mass stand-in: sitl/plant.py -> quad/vehicle_plant.py
    (r"flocking\.sitl\.plant\b", "flocking.quad.vehicle_plant", None),
    (r"\bPointState\b", "PointMassState", None),
    # sitl/params.py -> sitl/param_store.py (ArduPilot's parameters, not a dataclass of them)
    (r"flocking\.sitl\.params\b", "flocking.sitl.param_store", None),
    # formation/sim_fleet.py SimFleet -> formation/model_fleet.py ModelFleet
    (
        r"flocking\.formation\.sim_fleet\.SimFleet\b",
        "flocking.formation.model_fleet.ModelFleet",
        None,
    ),
    (
        r"from flocking\.formation\.sim_fleet import SimFleet\b",
        "from flocking.formation.model_fleet import ModelFleet",
        None,
    ),
    (r"flocking\.formation\.sim_fleet\b", "flocking.formation.model_fleet", None),
    # sitl's default_plant -> default_vehicle_plant (the engine's default_plant stays)
    (
        r"\bdefault_plant\b",
        "default_vehicle_plant",
        lambda p: "sitl" in p or "bench_station" in p or "tests/gcs" in p,
    ),
    # sitl cli's status_lines -> vehicle_status_lines (the station's status_lines stays)
    (r"\bstatus_lines\b", "vehicle_status_lines", lambda p: p.endswith("sitl/cli.py")),
    # gcs/link.py Station -> StationLinks
    (r"\bStation\b(?!Run|Config|\w)", "StationLinks", lambda p: p.endswith(".py") and ("gcs" in p)),
]
# per-file rules (names local to a module)
FILE_RULES = {
    "src/flocking/formation/model_fleet.py": [(r"\bSimFleet\b", "ModelFleet")],
    "src/flocking/formation/run.py": [(r"\bSimFleet\b", "ModelFleet")],
    "src/flocking/formation/fleet.py": [(r"\bSimFleet\b", "ModelFleet")],
    "src/flocking/quad/vehicle_plant.py": [
        (r"\bPlantState\b", "VehicleReadout"),
        (r"class Plant\(Protocol\)", "class VehiclePlant(Protocol)"),
        (r":class:`Plant`", ":class:`VehiclePlant`"),
    ],
    "src/flocking/sitl/quad_plant.py": [
        (r"\bPlantState\b", "VehicleReadout"),
        (r"~flocking\.sitl\.plant\.Plant\b", "~flocking.quad.vehicle_plant.VehiclePlant"),
        (r"~flocking\.quad\.vehicle_plant\.Plant\b", "~flocking.quad.vehicle_plant.VehiclePlant"),
    ],
    "src/flocking/sitl/sim_vehicle.py": [
        (r"\bPlant\b(?!State)", "VehiclePlant"),
        (
            r"from flocking\.quad\.vehicle_plant import VehiclePlant, PointMassPlant, Setpoint",
            "from flocking.quad.setpoint import Setpoint\n"
            "from flocking.quad.vehicle_plant import PointMassPlant, VehiclePlant",
        ),
        (r"sp = Setpoint\(\n(\s*)p=", r"sp = Setpoint(\n\1position="),
        (r"\n(\s*)v=room\.vec_to_room", r"\n\1velocity=room.vec_to_room"),
        (r"\n(\s*)a=room\.vec_to_room", r"\n\1acceleration=room.vec_to_room"),
    ],
}


def files():
    """The files the rules run over."""
    for r in ROOTS:
        p = pathlib.Path(r)
        if p.is_file():
            yield p
        else:
            yield from (
                q
                for q in p.rglob("*")
                if q.suffix in (".py", ".md", ".toml") and "_build" not in q.parts
            )


changed = []
for f in files():
    s = f.read_text()
    new = s
    for pat, rep, flt in RULES:
        if flt is None or flt(str(f)):
            new = re.sub(pat, rep, new)
    for pat, rep in FILE_RULES.get(str(f), []):
        new = re.sub(pat, rep, new)
    if new != s:
        f.write_text(new)
        changed.append(str(f))
print("\n".join(changed))
