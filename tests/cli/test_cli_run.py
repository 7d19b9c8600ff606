"""`flocking run`, `scenarios` and `animate` as a user drives them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import flocking, write_tiny


def test_run_writes_the_run_folder(tmp_path):
    scen = write_tiny(tmp_path)
    out = tmp_path / "run"
    res = flocking("run", str(scen), "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    for name in ("trajectory.npz", "scenario.toml", "metrics.json", "final.png", "snapshots.png"):
        assert (out / name).stat().st_size > 0, name
    with np.load(out / "trajectory.npz") as z:
        T = z["t"].shape[0]
        assert z["q"].shape == (T, 12, 2)
        assert z["p"].shape == (T, 12, 2)
        assert z["case"].shape == (T, 12)
        assert set(np.unique(z["case"])) <= set(range(6))
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["algorithm"] == "fmoa"
    assert metrics["agent_steps_inside"] == 0


def test_resolved_scenario_reproduces_the_run_bit_for_bit(tmp_path):
    scen = write_tiny(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    assert flocking("run", str(scen), "--out", str(a), "--no-plot", "--quiet").returncode == 0
    res = flocking("run", str(a / "scenario.toml"), "--out", str(b), "--no-plot", "--quiet")
    assert res.returncode == 0, res.stderr
    with np.load(a / "trajectory.npz") as za, np.load(b / "trajectory.npz") as zb:
        for key in ("t", "q", "p", "path", "case"):
            assert np.array_equal(za[key], zb[key]), key


def test_seed_algorithm_and_set_override_the_file(tmp_path):
    scen = write_tiny(tmp_path)
    out = tmp_path / "o"
    res = flocking(
        "run",
        str(scen),
        "--algorithm",
        "olfati-saber",
        "--seed",
        "9",
        "--set",
        "agents.count=7",
        "--set",
        "c1_alpha=4",
        "--record-every",
        "10",
        "--out",
        str(out),
        "--no-plot",
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    text = (out / "scenario.toml").read_text()
    assert 'algorithm = "olfati-saber"' in text
    assert "seed = 9" in text
    assert "count = 7" in text
    assert "c1_alpha = 4.0" in text
    assert "record_every = 10" in text
    with np.load(out / "trajectory.npz") as z:
        assert z["q"].shape[1] == 7
        assert "case" not in z


BAD = [
    ("[stop]\ncolour = 1\n", "stop.colour: unknown key"),
    ('[stop]\nwhen_settled = "yes"\n', "stop.when_settled: must be true or false"),
    ('[target]\nposition = [1.0, "x"]\n', "not valid TOML"),
    (
        "[[obstacles.spheres]]\ncenter = [60.0, 40.0]\n",
        "obstacles.spheres[1].radius: missing value",
    ),
    (
        "[[obstacles.spheres]]\ncenter = [60.0, 40.0]\nradius = -2.0\n",
        "obstacles.spheres[1].radius: must be > 0",
    ),
    ("[params]\nd = nan\n", "params.d: must be finite"),
    ("[params]\nr = inf\n", "params.r: must be finite"),
    (
        "[[obstacles.spheres]]\ncenter = [10.0, 10.0]\nradius = 3.0\n",
        "obstacles.spheres[1]: overlaps agents.region",
    ),
    ("[params]\nh_alpha = 1.5\n", "params: h_alpha must lie in (0, 1)"),
]


@pytest.mark.parametrize("extra, message", BAD)
def test_bad_scenario_is_refused_in_one_line(tmp_path, extra, message):
    scen = write_tiny(tmp_path, extra)
    res = flocking("run", str(scen), "--out", str(tmp_path / "x"), "--quiet")
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(scen) in lines[0]
    assert message in lines[0]
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "simulation.dt=0"], "simulation.dt: must be > 0"),
        (["--set", "simulation.dt=-0.1"], "simulation.dt: must be > 0"),
        (["--set", "nonsense"], "expected KEY=VALUE"),
        (["--set", "dim=4"], "dim: must be 2 or 3"),
    ],
)
def test_bad_overrides_are_refused(tmp_path, args, message):
    scen = write_tiny(tmp_path)
    res = flocking("run", str(scen), *args, "--out", str(tmp_path / "x"), "--quiet")
    assert res.returncode == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr


def test_missing_file_and_bad_toml(tmp_path):
    res = flocking("run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "x"))
    assert res.returncode == 2
    assert "neither a file nor a built-in scenario" in res.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[agents\ncount = 3\n")
    res = flocking("run", str(broken), "--out", str(tmp_path / "x"))
    assert res.returncode == 2
    assert "not valid TOML" in res.stderr
    assert "Traceback" not in res.stderr


def test_scenarios_lists_and_resolves_builtins():
    res = flocking("scenarios")
    assert res.returncode == 0
    for name in ("paper", "split-rejoin", "squeeze", "u-trap", "door"):
        assert name in res.stdout
    res = flocking("scenarios", "split-rejoin")
    assert res.returncode == 0
    assert "center = [100.0, 20.0]" in res.stdout
    assert "c1_gamma" in res.stdout  # every default is filled in


def test_animate_writes_a_gif(tmp_path):
    scen = write_tiny(tmp_path)
    out = tmp_path / "run"
    assert flocking("run", str(scen), "--out", str(out), "--no-plot", "--quiet").returncode == 0
    res = flocking("animate", str(out), "--out", str(tmp_path / "a.gif"), "--fps", "5")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "a.gif").read_bytes()[:3] == b"GIF"


def test_animate_refuses_a_folder_that_is_not_a_run(tmp_path):
    res = flocking("animate", str(tmp_path))
    assert res.returncode == 2
    assert "is this a `flocking run` folder?" in res.stderr


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_3d_example_runs_in_3d(tmp_path):
    out = tmp_path / "s3d"
    res = flocking("run", str(EXAMPLES / "sphere-3d.toml"), "--set", "simulation.duration=20.0",
                   "--out", str(out), "--no-plot", "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    with np.load(out / "trajectory.npz") as z:
        assert z["q"].shape[1:] == (60, 3)
        assert z["inside_steps"].sum() == 0
    assert json.loads((out / "metrics.json").read_text())["dim"] == 3


@pytest.mark.parametrize("spec", ["sweep-small.toml", "grid-d.toml", "grid-n.toml"])
def test_example_sweep_files_are_valid(spec):
    from flocking.experiments.sweep_spec import load_sweep_spec

    s = load_sweep_spec(EXAMPLES / spec)
    assert s.algorithms == ["fmoa", "olfati-saber"]
    assert len(s.grid_points) >= 3
