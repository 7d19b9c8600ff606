"""Output files: whole or absent, the usual mode, a marker written last, no backend forced."""

from __future__ import annotations

import io
import json
import os
import stat
import subprocess
import sys

import numpy as np
import pytest

from cli_helpers import flocking, write_tiny
from flocking.base.atomic import atomic_path, file_mode, remove_stale_temporaries, write_text
from flocking.runs.cli import TimeProgress
from hostile_helpers import env


def test_atomic_write_keeps_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "f.txt"
    write_text(target, "old")
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]  # no temporary left


def test_outputs_get_the_mode_of_an_ordinary_new_file(tmp_path):
    scen = write_tiny(tmp_path)
    out = tmp_path / "run"
    res = flocking("run", str(scen), "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr
    plain = tmp_path / "plain"
    plain.write_text("x")
    expected = stat.S_IMODE(plain.stat().st_mode)
    assert expected == file_mode()
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert set(modes) == {"trajectory.npz", "scenario.toml", "metrics.json", "final.png",
                          "snapshots.png", "complete.json"}  # fmt: skip
    assert all(m == expected for m in modes.values()), modes
    marker = json.loads((out / "complete.json").read_text())
    assert set(marker["files"]) == set(modes) - {"complete.json"}
    assert marker["backend"] in ("numpy", "numba") and marker["version"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["backend"] == marker["backend"]


def test_a_rerun_that_fails_leaves_the_folder_marked_partial(tmp_path):
    scen = write_tiny(tmp_path)
    out = tmp_path / "run"
    assert flocking("run", str(scen), "--out", str(out), "--no-plot", "--quiet").returncode == 0
    assert (out / "complete.json").exists()
    (out / ".trajectory.npz.abcd1234.tmp.npz").write_bytes(b"PK")  # left by a kill -9
    from flocking.base.outdir import writing_folder

    with pytest.raises(RuntimeError), writing_folder(out):
        raise RuntimeError("the run died")
    assert not (out / "complete.json").exists()
    assert not any(p.name.startswith(".") for p in out.iterdir())


def test_stale_temporaries_are_recognised_and_nothing_else(tmp_path):
    for name in (".a.png.k2j3h4l5.tmp.png", ".runs.jsonl.zzzzzzzz.tmp", ".hidden", "a.tmp"):
        (tmp_path / name).write_text("x")
    removed = {p.name for p in remove_stale_temporaries(tmp_path)}
    assert removed == {".a.png.k2j3h4l5.tmp.png", ".runs.jsonl.zzzzzzzz.tmp"}


def test_library_plotting_does_not_choose_a_backend(tmp_path):
    code = (
        "import matplotlib, numpy as np\n"
        "from flocking.model.obstacles import Obstacles\n"
        "from flocking.runs.plots import panels_figure, save_figure\n"
        "from flocking.model.trajectory import Trajectory\n"
        "n=3; T=2\n"
        "tr=Trajectory(t=np.arange(T)*1.0,q=np.random.default_rng(0).uniform(0,9,(T,n,2)),"
        "p=np.ones((T,n,2)),path=np.zeros((T,n)),labels=None,target_q=None,target_p=None,"
        "stop_reason='duration',dt=0.01,min_clearance_steps=np.full(n,np.inf),"
        "inside_steps=np.zeros(n,dtype=np.int64))\n"
        "save_figure(panels_figure(tr, Obstacles.from_lists(2, [], []), 7.0, 1.0), 'p.png')\n"
        "from flocking.formation.plots import flight_figure\n"
        "q3=np.random.default_rng(1).uniform(0,5,(4,n,3))\n"
        "save_figure(flight_figure(np.arange(4)*1.0, q3, q3[-1], Obstacles.from_lists(3, "
        "[([2.0, 2.0, 2.0], 0.5)], []), 0.1), 'f.png')\n"
        "from flocking.localization import box_layout, run_monte_carlo, MonteCarloConfig\n"
        "from flocking.localization.plots import plot_error_cdf\n"
        "r=run_monte_carlo(box_layout(), MonteCarloConfig(n_trials=5, methods=('lls',)), "
        "np.random.default_rng(0))\n"
        "plot_error_cdf(r, 'c.png')\n"
        "print(matplotlib.get_backend())\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, env={**env(), "MPLBACKEND": "svg"}, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "svg"
    for name in ("p.png", "f.png", "c.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


def _feed(progress, times, duration, clock):
    for t in times:
        clock[0] += 0.3
        progress(t, duration)
    progress.done()


def test_progress_off_a_terminal_shows_the_run_going(tmp_path):
    clock = [0.0]
    buf = io.StringIO()
    p = TimeProgress("x", stream=buf, clock=lambda: clock[0])
    # a 20 s run recorded every 0.5 s, 0.3 s of wall time per frame
    _feed(p, np.arange(0.5, 20.01, 0.5), 20.0, clock)
    lines = buf.getvalue().splitlines()
    assert 5 <= len(lines) <= 13, lines  # about one per tenth, not one per frame
    assert lines[0].startswith("x: t =     0.5") and "20.0 / 20.0" in lines[-1]
    # a short run still shows its end
    buf2 = io.StringIO()
    clock[0] = 0.0
    _feed(TimeProgress("y", stream=buf2, clock=lambda: clock[0]), [0.2, 0.4, 0.6], 0.6, clock)
    assert "0.6 / 0.6" in buf2.getvalue().splitlines()[-1]


def test_compare_where_every_run_raises_says_so_in_one_line(tmp_path):
    crowd = write_tiny(tmp_path, "", name="crowd.toml")
    crowd.write_text(crowd.read_text().replace("count = 12", "count = 400"))  # cannot be placed
    ok = write_tiny(tmp_path, name="ok.toml")
    ok.write_text(ok.read_text().replace("duration = 15.0", "duration = 2.0"))
    res = flocking("compare", "crowd.toml", "--seeds", "1", "--out", "c", "--quiet",
                   "--workers", "1", cwd=tmp_path)  # fmt: skip
    assert res.returncode == 1
    assert "Traceback" not in res.stderr
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith("flocking: error: all 2 runs raised") and "cannot place" in line
    assert (tmp_path / "c" / "summary.md").exists() and (tmp_path / "c" / "complete.json").exists()
    for line in (tmp_path / "c" / "runs.jsonl").read_text().splitlines():
        row = json.loads(line)  # a failed row still says what it was and where it ran
        assert row["status"] == "failed" and row["scenario"] == "crowd.toml"
        assert {"algorithm", "seed", "backend", "version"} <= set(row)
    res = flocking("compare", "crowd.toml", "ok.toml", "--seeds", "1", "--out", "d", "--quiet",
                   "--workers", "1", cwd=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip().splitlines() == [
        "flocking: warning: 2 of 4 runs raised; see d/runs.jsonl"
    ]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_an_unwritable_out_is_refused_before_the_run(tmp_path):
    scen = write_tiny(tmp_path)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        res = flocking("run", str(scen), "--out", str(locked / "o"), "--quiet")
    finally:
        locked.chmod(0o700)
    assert res.returncode == 2 and "permission denied" in res.stderr


def test_demo_calls_the_commands_and_checks_its_seeds_first(tmp_path, monkeypatch):
    import flocking.experiments.cli as ecli
    import flocking.runs.cli as rcli
    from flocking import demo
    from flocking.base.errors import UsageError

    calls = []
    monkeypatch.setattr(rcli, "run_command", lambda *a, **k: calls.append(("run", a, k)) or 0)
    monkeypatch.setattr(ecli, "compare_command", lambda *a, **k: calls.append(("cmp", a, k)) or 0)
    with pytest.raises(UsageError, match="--seeds"):
        demo.demo_command(tmp_path / "o", seeds=0)
    assert calls == []
    assert demo.demo_command(tmp_path / "o", seeds=2, quiet=True) == 0
    assert [c[0] for c in calls] == ["run", "cmp"]
    assert calls[0][1] == ("paper", tmp_path / "o" / "paper-fmoa")
    assert calls[1][1] == (["paper", "head-on", "behind"], "fmoa,olfati-saber", 2,
                           tmp_path / "o" / "compare")  # fmt: skip
