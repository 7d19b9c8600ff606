"""Formation flights through ``flocking compare``: the same resumable engine, keyed by content."""

from __future__ import annotations

import json
import subprocess
import sys


def compare(args, out):
    cmd = [sys.executable, "-m", "flocking.cli", "compare", *args, "--out", str(out), "--quiet"]
    return subprocess.run(cmd, capture_output=True, text=True)


def rows(out):
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line]


def test_formation_compare_runs_pairs_and_resumes(tmp_path):
    out = tmp_path / "cmp"

    def args_for(duration: str) -> list[str]:
        return ["formation-same-height", "--algorithms", "direct,capt", "--seeds", "2", "--set",
                f"simulation.duration={duration}", "--workers", "1"]  # fmt: skip

    args = args_for("1")
    first = compare(args, out)
    assert first.returncode == 0, first.stderr
    got = rows(out)
    assert sorted((r["algorithm"], r["seed"]) for r in got) == [
        ("capt", 0), ("capt", 1), ("direct", 0), ("direct", 1)
    ]  # fmt: skip
    assert "path / capt" in (out / "summary.md").read_text()
    assert (out / "complete.json").is_file()
    # the same comparison again runs nothing new; a changed duration reruns everything
    again = compare(args, out)
    assert again.returncode == 0 and len(rows(out)) == 4
    longer = compare(args_for("1.5"), out)
    assert longer.returncode == 0 and len(rows(out)) == 8


def test_mixing_formation_and_flocking_scenarios_is_refused(tmp_path):
    bad = compare(["formation-same-height", "paper"], tmp_path / "x")
    assert bad.returncode == 2 and "mixes formation and flocking" in bad.stderr
    law = compare(["formation-same-height", "--algorithms", "warp"], tmp_path / "y")
    assert law.returncode == 2 and "guidance law" in law.stderr


def test_formation_sweep_over_a_grid_gives_a_column_per_key(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(
        'scenarios = ["formation-same-height"]\nalgorithms = ["direct"]\nseeds = 1\n'
        'set = ["simulation.duration=1", "localization.enabled=true"]\n'
        '[grid]\n"localization.sigma" = [0.05, 0.2]\n'
    )
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "flocking.cli", "sweep", str(spec), "--out", str(out),
           "--quiet", "--workers", "1"]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    got = rows(out)
    assert sorted(r["localization.sigma"] for r in got) == [0.05, 0.2]
    # more ranging noise, larger localization error
    by = {r["localization.sigma"]: r["localization_rmse"] for r in got}
    assert by[0.2] > by[0.05]
    assert "localization.sigma" in (out / "summary.md").read_text()
