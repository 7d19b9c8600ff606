"""`flocking compare` and `flocking sweep` end to end on tiny scenarios."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from cli_helpers import flocking, write_tiny


def _rows(folder):
    return [json.loads(line) for line in (folder / "runs.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_compare_runs_both_algorithms_on_the_same_starts_and_resumes(tmp_path):
    a = write_tiny(tmp_path, name="a.toml")
    b = write_tiny(
        tmp_path, "\n[[obstacles.spheres]]\ncenter = [60.0, 35.0]\nradius = 4.0\n", name="b.toml"
    )
    out = tmp_path / "cmp"
    args = ("compare", str(a), str(b), "--seeds", "2", "--out", str(out), "--quiet")
    res = flocking(*args, "--workers", "2")
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == 2 * 2 * 2
    assert all(r["status"] == "ok" for r in rows)
    # same seed, same start: the initial positions are identical across algorithms
    with (
        np.load(out / "runs" / "a-fmoa" / "trajectory.npz") as zf,
        np.load(out / "runs" / "a-olfati-saber" / "trajectory.npz") as zo,
    ):
        assert np.array_equal(zf["q"][0], zo["q"][0])
        assert not np.array_equal(zf["q"][-1], zo["q"][-1])
    summary = (out / "summary.md").read_text()
    assert "flocking path length" in summary
    assert "path length / olfati-saber" in summary
    assert (out / "figure7.png").stat().st_size > 0
    assert (out / "figure6-a.png").stat().st_size > 0
    with open(out / "runs.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 8
    assert {"flocking_path_length", "success", "min_clearance"} <= set(table[0])

    # a second call finds every run stored and runs nothing again
    res = flocking(*args, "--workers", "1")
    assert res.returncode == 0, res.stderr
    assert len(_rows(out)) == 8


def test_compare_refuses_bad_input_before_running(tmp_path):
    res = flocking("compare", "no-such-layout", "--seeds", "1", "--out", str(tmp_path / "c"))
    assert res.returncode == 2
    assert "neither a file nor a built-in scenario" in res.stderr
    scen = write_tiny(tmp_path)
    res = flocking("compare", str(scen), "--algorithms", "fmoa,boids", "--out", str(tmp_path / "c"))
    assert res.returncode == 2
    assert "unknown 'boids'" in res.stderr
    assert not (tmp_path / "c" / "runs.jsonl").exists()


@pytest.mark.slow
def test_sweep_runs_a_grid_and_labels_each_row(tmp_path):
    scen = write_tiny(tmp_path)
    spec = tmp_path / "grid.toml"
    spec.write_text(
        'scenarios = ["tiny.toml"]\nalgorithms = ["fmoa", "olfati-saber"]\nseeds = 1\n'
        'set = ["simulation.duration=5.0"]\n[grid]\n"params.r_safe" = [1.0, 3.0]\n'
    )
    assert scen.exists()
    out = tmp_path / "sw"
    res = flocking("sweep", str(spec), "--out", str(out), "--workers", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    rows = _rows(out)
    assert len(rows) == 4
    assert sorted({r["params.r_safe"] for r in rows}) == [1.0, 3.0]
    assert "params.r_safe" in (out / "summary.md").read_text()
    # it says what it wrote, and wrote what it says (no Figure 7 or 6 for a grid)
    (wrote,) = [line for line in res.stdout.splitlines() if line.startswith("wrote ")]
    names = wrote[len(f"wrote {out}/") :].split(", ")
    assert names == ["runs.jsonl", "runs.csv", "summary.md", "complete.json"]
    assert all((out / n).is_file() for n in names)


def test_sweep_refuses_a_bad_spec(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('scenarios = ["paper"]\nseeds = 0\n')
    res = flocking("sweep", str(spec), "--out", str(tmp_path / "sw"))
    assert res.returncode == 2
    assert "seeds: must be >= 1" in res.stderr
    spec.write_text('scenarios = ["paper"]\n[grid]\n"params.d" = [-1.0]\n')
    res = flocking("sweep", str(spec), "--out", str(tmp_path / "sw"))
    assert res.returncode == 2
    assert "params: d must be > 0" in res.stderr
