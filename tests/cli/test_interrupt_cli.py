"""Interrupted `run` and `compare` (SIGINT, SIGKILL at varied moments): files whole, rerun ok.

Moments are fractions of a measured uninterrupted run, so they fall in the simulation, in the
saving of the arrays and in the drawing of the figures on any machine.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import pytest

from cli_helpers import TINY
from hostile_helpers import assert_whole, cli, command, env, temporaries

RUN = TINY.replace("duration = 15.0", "duration = 12.0").replace(
    "record_every = 50", "record_every = 5"
)


def _start(args, cwd):
    return subprocess.Popen(command(*args), cwd=cwd, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip


def _interrupt(proc, delay, sig):
    time.sleep(delay)
    if proc.poll() is None:
        os.killpg(proc.pid, sig)  # the whole job, workers included, as a terminal or a kill -9
    out, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.fixture(scope="module")
def run_time(tmp_path_factory):
    """Wall time of one uninterrupted `flocking run` of RUN here."""
    root = tmp_path_factory.mktemp("timing")
    (root / "s.toml").write_text(RUN)
    start = time.monotonic()
    res = cli("run", "s.toml", "--out", "o", "--quiet", cwd=root)
    assert res.returncode == 0, res.stderr
    return time.monotonic() - start


def _check_run_folder(folder, code, err, sig):
    assert "Traceback" not in err, err
    if sig == signal.SIGINT and code == -signal.SIGINT:
        # the interrupt hit the interpreter's exit, after the command had finished
        assert (folder / "complete.json").exists(), err
    elif sig == signal.SIGINT and code != 0:
        assert code == 130 and "interrupted" in err
        assert not temporaries(folder), "SIGINT left a temporary file"
    if folder.exists():
        assert_whole(folder)
        marker = folder / "complete.json"
        if marker.exists():  # complete means every listed file is there
            for name in json.loads(marker.read_text())["files"]:
                assert (folder / name).is_file(), name


@pytest.mark.parametrize(
    "sig, fraction",
    [(signal.SIGINT, 0.55), (signal.SIGKILL, 0.8)]
    + [pytest.param(s, f, marks=pytest.mark.slow) for s in (signal.SIGINT, signal.SIGKILL)
       for f in (0.4, 0.7, 0.9, 0.97)],
)  # fmt: skip
def test_interrupted_run_leaves_whole_files_and_reruns(tmp_path, run_time, sig, fraction):
    (tmp_path / "s.toml").write_text(RUN)
    args = ["run", "s.toml", "--out", "o", "--quiet"]
    code, err = _interrupt(_start(args, tmp_path), fraction * run_time, sig)
    folder = tmp_path / "o"
    _check_run_folder(folder, code, err, sig)
    res = cli(*args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (folder / "complete.json").exists()
    assert not temporaries(folder), "the rerun left a temporary file behind"
    assert len(assert_whole(folder)) == 6


COMPARE = ["compare", "a.toml", "b.toml", "--seeds", "2", "--out", "c", "--quiet", "--workers", "2"]


def _two(tmp_path):
    short = TINY.replace("duration = 15.0", "duration = 4.0")
    (tmp_path / "a.toml").write_text(short)
    (tmp_path / "b.toml").write_text(short.replace('name = "tiny"', 'name = "b"'))


COMPARE_MOMENTS = [
    (signal.SIGINT, 3.0),
    (signal.SIGKILL, 4.0),
    pytest.param(signal.SIGKILL, 6.0, marks=pytest.mark.slow),
]


@pytest.mark.parametrize("sig, delay", COMPARE_MOMENTS)
def test_interrupted_compare_resumes(tmp_path, sig, delay):
    _two(tmp_path)
    code, err = _interrupt(_start(COMPARE, tmp_path), delay, sig)
    assert "Traceback" not in err, err
    out = tmp_path / "c"
    if out.exists():
        assert_whole(out)
    res = cli(*COMPARE, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line]
    ids = [r["id"] for r in rows]
    assert len(set(ids)) == 8 == len(ids), "a run was stored twice"
    assert (out / "complete.json").exists() and not temporaries(out)
    assert_whole(out)


def _wait_locked(folder, proc, timeout: float = 120.0) -> bool:
    """Until ``proc`` holds ``folder``'s lock (flocking.base.outdir.folder_lock's flock, as
    /proc/locks lists it: probing by taking the lock could refuse ``proc`` its own)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if folder.is_dir():
            inode = f":{os.stat(folder).st_ino} "
            with open("/proc/locks") as locks:
                if any("FLOCK" in line and inode in line for line in locks):
                    return True
        time.sleep(0.02)
    return False


def test_two_compares_on_one_out_the_second_is_refused(tmp_path):
    _two(tmp_path)
    first = _start(COMPARE, tmp_path)
    try:
        assert _wait_locked(tmp_path / "c", first), "the first comparison never locked c/"
        # held still while the second one runs, so that it is still writing whatever the load
        os.kill(first.pid, signal.SIGSTOP)  # the main process (holding the lock), not its pool
        try:
            res = cli(*COMPARE, cwd=tmp_path)
        finally:
            os.kill(first.pid, signal.SIGCONT)
        assert res.returncode == 2, res.stderr
        assert "another flocking process is writing into this folder" in res.stderr
    finally:
        out, err = first.communicate(timeout=180)
    assert first.returncode == 0, err
    ids = [json.loads(x)["id"] for x in (tmp_path / "c" / "runs.jsonl").read_text().splitlines()]
    assert len(ids) == len(set(ids)) == 8
