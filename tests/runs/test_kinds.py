"""The run kinds (:mod:`flocking.runs.kinds`) are found where their wing was never imported."""

from __future__ import annotations

import os
import subprocess
import sys

SRC = os.path.join(os.path.dirname(__file__), "..", "..", "src")


def test_a_formation_spec_finds_its_kind_without_importing_the_wing_first():
    code = (
        "import sys\n"
        "from flocking.runs.kinds import kind_of\n"
        "assert 'flocking.formation' not in sys.modules\n"
        "print(kind_of('formation-layers').name, kind_of('paper'))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.path.abspath(SRC)}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split() == ["formation", "None"]
