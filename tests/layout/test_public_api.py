"""The public API (``flocking.__all__`` and each wing's) and the old paths of moved modules."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import pytest

import flocking
from flocking.base.moved import MOVED

WINGS = [
    "flocking",
    "flocking.base",
    "flocking.model",
    "flocking.algorithms",
    "flocking.engine",
    "flocking.scenarios",
    "flocking.runs",
    "flocking.experiments",
    "flocking.localization",
    "flocking.quad",
    "flocking.formation",
    "flocking.mavlink",
    "flocking.gcs",
    "flocking.sitl",
]


@pytest.mark.parametrize("package", WINGS)
def test_every_public_name_imports(package):
    mod = importlib.import_module(package)
    assert mod.__all__, f"{package} names no public API"
    assert len(set(mod.__all__)) == len(mod.__all__)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, f"{package}.{name}"
    assert set(mod.__all__) <= set(dir(mod))


def test_import_flocking_is_light():
    """``import flocking`` imports no engine, no matplotlib and no pymavlink."""
    code = (
        "import sys, flocking; "
        "print(sorted(m for m in sys.modules if m.startswith(('flocking.', 'matplotlib', "
        "'pymavlink', 'scipy'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = eval(out.stdout)
    assert all(m.startswith("flocking.base") for m in loaded), loaded


def test_the_readme_example_runs_through_the_public_api():
    scen = flocking.load_scenario("paper", ["simulation.duration=0.5"], algorithm="fmoa", seed=0)
    result = flocking.run_scenario(scen)
    assert result.trajectory.q.ndim == 3 and result.trajectory.q.shape[2] == 2
    assert result.trajectory.t[-1] > 0


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_still_imports_with_a_deprecation_warning(old):
    sys.modules.pop(old, None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        mod = importlib.import_module(old)
    assert mod is importlib.import_module(MOVED[old])
    assert any(issubclass(w.category, DeprecationWarning) and old in str(w.message) for w in caught)


def test_a_renamed_attribute_reads_and_writes_the_new_one_with_a_warning():
    from flocking.base.moved import renamed

    class Thing:
        p = renamed("q")

        def __init__(self):
            self.q = 1.0

    t = Thing()
    with pytest.warns(DeprecationWarning, match=r"Thing\.p is now \.q"):
        assert t.p == 1.0
    with pytest.warns(DeprecationWarning):
        t.p = 2.0
    assert t.q == 2.0 and "p" not in vars(t)
    assert isinstance(Thing.p, renamed)
