"""One gravity: the quadrotor model's (RotorPy's 9.81 m/s^2, so that the oracle comparison of
tests/quad holds) is the one every vehicle model reads; no module writes another."""

from __future__ import annotations

import ast
from pathlib import Path

import flocking
from flocking.quad import params, vehicle_plant

SRC = Path(flocking.__file__).parent


def test_the_point_mass_reads_the_quads_gravity():
    assert vehicle_plant.GRAVITY is params.GRAVITY == params.IRIS.gravity == 9.81


def test_no_module_writes_a_gravity_of_its_own():
    found = []
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, float)
                and (9.7 < node.value < 9.9)
            ):
                found.append(f"{path.relative_to(SRC)}:{node.lineno}")
    assert found == ["quad/params.py:32"]
