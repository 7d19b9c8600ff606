"""A resumable comparison recognises a run by what it contains, not by how it was named.

Issue 9's defect: edit a scenario file between two `flocking compare` calls and the edited runs
must run again while the others are kept, wherever the command is started from. Also: rows that
cannot be reused are run again with one warning, and a reused --out never shows figures of an
earlier comparison.
"""

from __future__ import annotations

import json
import shutil

import pytest

from cli_helpers import flocking, write_tiny

SHORT = "\n".join(["[simulation]", "duration = 3.0", "record_every = 50", ""])


def _tiny(folder, name, count=8, duration=3.0):
    text = (
        write_tiny(folder, name=name)
        .read_text()
        .replace("count = 12", f"count = {count}")
        .replace("duration = 15.0", f"duration = {duration}")
    )
    path = folder / name
    path.write_text(text)
    return path


def _rows(out):
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


def _compare(*args, cwd=None):
    res = flocking("compare", *args, "--seeds", "1", "--workers", "1", "--quiet", cwd=cwd)
    assert res.returncode == 0, res.stderr
    return res


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """Two tiny scenario files and one comparison of them."""
    root = tmp_path_factory.mktemp("resume")
    a, b = _tiny(root, "a.toml"), _tiny(root, "b.toml", count=9)
    out = root / "cmp"
    _compare("a.toml", "b.toml", "--out", "cmp", cwd=root)
    return root, a, b, out


def test_rows_record_backend_version_and_resolved_identity(first):
    from flocking import __version__

    root, _, _, out = first
    rows = _rows(out)
    assert len(rows) == 4
    for r in rows:
        assert r["version"] == __version__
        assert r["backend"] in ("numpy", "numba")
    metrics = json.loads((out / "runs" / "a-fmoa" / "metrics.json").read_text())
    assert metrics["backend"] in ("numpy", "numba") and metrics["version"] == __version__
    # ids carry no path: the same rows from another working directory, by another path
    _compare(str(root / "a.toml"), str(root / "b.toml"), "--out", str(out), cwd=root.parent)
    assert len(_rows(out)) == 4


def test_an_edited_scenario_reruns_and_the_other_is_kept(first, tmp_path):
    root, _, _, out0 = first
    work = tmp_path / "w"
    shutil.copytree(root, work)
    out = work / "cmp"
    before = {r["id"]: r for r in _rows(out)}
    _tiny(work, "a.toml", count=20, duration=6.0)  # the edit of the issue: 8 -> 20, 3 -> 6 s
    _compare("a.toml", "b.toml", "--out", "cmp", cwd=work)
    rows = _rows(out)
    new = [r for r in rows if r["id"] not in before]
    assert len(rows) == 6 and len(new) == 2
    assert {r["scenario"] for r in new} == {"a.toml"}
    assert all(r["n"] == 20 and r["t_end"] == pytest.approx(6.0) for r in new)
    kept_b = [r for r in rows if r["scenario"] == "b.toml"]
    assert len(kept_b) == 2 and all(r["id"] in before for r in kept_b)
    # the summary and the Figure 6 run folder are the edited scenario's
    scen = (out / "runs" / "a-fmoa" / "scenario.toml").read_text()
    assert "count = 20" in scen
    assert "| a.toml | fmoa | 1 |" in (out / "summary.md").read_text()


def test_unusable_rows_are_run_again_with_one_warning(first, tmp_path):
    root, _, _, _ = first
    work = tmp_path / "w"
    shutil.copytree(root, work)
    out = work / "cmp"
    rows = _rows(out)
    rows[0]["flocking_path_length"] = "long"  # a string where a number belongs
    rows[1] = {"id": rows[1]["id"], "status": "ok"}  # a row with no metrics
    lines = [json.dumps(r) for r in rows] + ['{"id": "trunc', "\x00\xff binary"]
    (out / "runs.jsonl").write_text("\n".join(lines) + "\n")
    res = flocking("compare", "a.toml", "b.toml", "--seeds", "1", "--workers", "1", "--quiet",
                   "--out", "cmp", cwd=work)  # fmt: skip
    assert res.returncode == 0, res.stderr
    warnings = [ln for ln in res.stderr.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "2 stored row(s) cannot be reused" in warnings[0]
    assert "Traceback" not in res.stderr
    latest = {}
    for line in (out / "runs.jsonl").read_text().splitlines():
        try:
            r = json.loads(line)
        except ValueError:
            continue
        latest[r["id"]] = r
    assert all(
        isinstance(r.get("flocking_path_length", 0.0), float | None) for r in latest.values()
    )


def test_reused_out_shows_only_this_comparisons_figures(first, tmp_path):
    root, _, _, _ = first
    work = tmp_path / "w"
    shutil.copytree(root, work)
    assert (work / "cmp" / "figure6-b.png").exists()
    _compare("a.toml", "--out", "cmp", cwd=work)
    marker = json.loads((work / "cmp" / "complete.json").read_text())
    assert "figure6-a.png" in marker["files"]
    assert not any(f.startswith("figure6-b") for f in marker["files"])
    assert not (work / "cmp" / "figure6-b.png").exists()


def test_overrides_on_a_resolved_scenario_recompute_derived_defaults(tmp_path):
    scen = write_tiny(tmp_path)
    assert flocking("run", str(scen), "--out", "a", "--no-plot", "--quiet",
                    cwd=tmp_path).returncode == 0  # fmt: skip
    resolved = tmp_path / "a" / "scenario.toml"
    assert "c2_alpha = 5.656854249492381" in resolved.read_text()  # 2 sqrt(8), written out
    res = flocking("run", str(resolved), "--set", "c1_alpha=4", "--set", "d=8", "--out", "b",
                   "--no-plot", "--quiet", cwd=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "b" / "scenario.toml").read_text()
    assert "c2_alpha = 4.0" in text  # 2 sqrt(4), recomputed
    assert "d_prime = 4.8" in text and "r_prime = 5.76" in text  # 0.6 d, 1.2 d_prime
    # a value the user chose is kept
    custom = tmp_path / "custom.toml"
    custom.write_text(
        resolved.read_text().replace("c2_alpha = 5.656854249492381", "c2_alpha = 1.5")
    )
    res = flocking("run", str(custom), "--set", "c1_alpha=4", "--out", "c", "--no-plot", "--quiet",
                   cwd=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "c2_alpha = 1.5" in (tmp_path / "c" / "scenario.toml").read_text()
