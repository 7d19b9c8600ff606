"""Tests for the sweep engine: storage, resumption, failures, backends, progress."""

from __future__ import annotations

import io
import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import experiments_taskfns as taskfns
import pytest

from flocking.experiments import (
    ExecutorError,
    ProgressBar,
    ProgressUpdate,
    RunStore,
    Task,
    format_duration,
    run_tasks,
)

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[1] / "src"


def make_tasks(n: int, marker_dir: Path | None = None, **extra) -> list[Task]:
    tasks = []
    for i in range(n):
        payload = {"name": f"t{i}", "x": i, "seed": i % 3, **extra}
        if marker_dir is not None:
            payload["marker_dir"] = str(marker_dir)
        tasks.append(Task(id=f"t{i}", payload=payload))
    return tasks


def call_counts(marker_dir: Path) -> Counter:
    return Counter(p.name.split(".")[0] for p in marker_dir.iterdir())


def strip_timing(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "elapsed_s"} for row in rows]


@pytest.fixture
def markers(tmp_path: Path) -> Path:
    path = tmp_path / "markers"
    path.mkdir()
    return path


# ------------------------------------------------------------------ store


def test_store_roundtrip_last_write_wins(tmp_path: Path) -> None:
    store = RunStore(tmp_path / "s")
    store.append({"id": "a", "status": "failed", "error": "E", "elapsed_s": 0.1})
    store.append({"id": "b", "status": "ok", "error": None, "elapsed_s": 0.2, "v": float("nan")})
    store.append({"id": "a", "status": "ok", "error": None, "elapsed_s": 0.3, "v": 1})
    rows = store.rows()
    assert [r["id"] for r in rows] == ["a", "b"]
    assert rows[0]["status"] == "ok" and rows[0]["v"] == 1
    assert rows[1]["v"] is None  # NaN is written as null: every line is strict JSON
    for line in store.path.read_text().splitlines():
        json.loads(line, parse_constant=lambda c: pytest.fail(f"non-standard token {c}"))
    assert store.done_ids() == {"a", "b"}
    assert len(store.history()) == 3
    assert store.path.read_text().count("\n") == 3


def test_store_rejects_bad_rows_without_writing(tmp_path: Path) -> None:
    store = RunStore(tmp_path)
    with pytest.raises(TypeError):
        store.append({"id": "a", "obj": object()})
    with pytest.raises(ValueError):
        store.append({"status": "ok"})
    assert not store.path.exists() or store.path.read_text() == ""


def test_truncated_last_line_is_tolerated(tmp_path: Path) -> None:
    tasks = make_tasks(4)
    run_tasks(tasks[:3], taskfns.square, tmp_path, workers=1, progress=False)
    with open(tmp_path / "runs.jsonl", "ab") as fh:
        fh.write(b'{"id": "t3", "status": "ok", "err')  # killed mid-write
    store = RunStore(tmp_path)
    assert sorted(store.done_ids()) == ["t0", "t1", "t2"]

    rows = run_tasks(tasks, taskfns.square, store, workers=1, progress=False)
    assert [r["status"] for r in rows] == ["ok"] * 4
    lines = store.path.read_bytes().split(b"\n")
    assert lines[-1] == b""
    assert lines[3].startswith(b'{"id": "t3", "status": "ok", "err') and lines[3].endswith(b"err")
    assert json.loads(lines[4])["id"] == "t3"  # new row not glued to the broken one
    assert sorted(store.done_ids()) == ["t0", "t1", "t2", "t3"]


# ------------------------------------------------------------------ resumption


def test_interrupted_serial_sweep_resumes(tmp_path: Path, markers: Path) -> None:
    stop = tmp_path / "stop"
    stop.touch()
    tasks = make_tasks(8, markers)
    tasks[5] = Task("t5", {**tasks[5].payload, "interrupt_if_exists": str(stop)})
    with pytest.raises(KeyboardInterrupt):
        run_tasks(tasks, taskfns.square, tmp_path / "store", workers=1, progress=False)
    assert RunStore(tmp_path / "store").done_ids() == {f"t{i}" for i in range(5)}

    stop.unlink()
    rows = run_tasks(tasks, taskfns.square, tmp_path / "store", workers=1, progress=False)
    assert [r["id"] for r in rows] == [t.id for t in tasks]
    assert [r["y"] for r in rows] == [i * i for i in range(8)]
    counts = call_counts(markers)
    assert counts == {f"t{i}": 2 if i == 5 else 1 for i in range(8)}


def test_killed_process_resumes(tmp_path: Path, markers: Path) -> None:
    """A sweep whose process dies abruptly (os._exit) loses nothing already run."""
    stop = tmp_path / "stop"
    stop.touch()
    store_dir = tmp_path / "store"
    script = textwrap.dedent(
        f"""
        import sys
        sys.path[:0] = [{str(HERE)!r}, {str(SRC)!r}]
        import experiments_taskfns as taskfns
        from flocking.experiments import Task, run_tasks
        tasks = [Task(f"t{{i}}", {{"name": f"t{{i}}", "x": i, "marker_dir": {str(markers)!r},
                  **({{"exit_if_exists": {str(stop)!r}}} if i == 4 else {{}})}})
                 for i in range(7)]
        run_tasks(tasks, taskfns.square, {str(store_dir)!r}, workers=1, progress=False)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], timeout=60, capture_output=True)
    assert proc.returncode == 3, proc.stderr.decode()
    assert RunStore(store_dir).done_ids() == {"t0", "t1", "t2", "t3"}

    stop.unlink()
    tasks = [
        Task(f"t{i}", {"name": f"t{i}", "x": i, "marker_dir": str(markers)})
        if i != 4
        else Task("t4", {"name": "t4", "x": 4, "marker_dir": str(markers), "exit_if_exists": ""})
        for i in range(7)
    ]
    rows = run_tasks(tasks, taskfns.square, store_dir, workers=1, progress=False)
    assert [r["y"] for r in rows] == [i * i for i in range(7)]
    assert call_counts(markers) == {f"t{i}": 2 if i == 4 else 1 for i in range(7)}


def test_subset_then_full_set_with_pool(tmp_path: Path, markers: Path) -> None:
    tasks = make_tasks(8, markers)
    first = run_tasks(tasks[:3], taskfns.square, tmp_path, workers=2, progress=False)
    rows = run_tasks(tasks, taskfns.square, tmp_path, workers=2, progress=False)
    assert rows[:3] == first
    assert [r["id"] for r in rows] == [t.id for t in tasks]
    assert all(r["status"] == "ok" for r in rows)
    assert call_counts(markers) == {t.id: 1 for t in tasks}
    # A third run does nothing and returns the same rows.
    assert run_tasks(tasks, taskfns.square, tmp_path, workers=2, progress=False) == rows
    assert sum(call_counts(markers).values()) == 8


# ------------------------------------------------------------------ failures


@pytest.mark.parametrize("workers", [1, 2])
def test_raising_task_is_recorded_and_others_complete(
    tmp_path: Path, markers: Path, workers: int
) -> None:
    flag = tmp_path / "fail-flag"
    flag.touch()
    tasks = make_tasks(6, markers)
    tasks[3] = Task("t3", {**tasks[3].payload, "fail_if_exists": str(flag)})
    rows = run_tasks(tasks, taskfns.square, tmp_path / "s", workers=workers, progress=False)

    assert [r["status"] for r in rows] == ["ok"] * 3 + ["failed"] + ["ok"] * 2
    failed = rows[3]
    assert failed["error"].startswith("ValueError: bad x=3")
    assert "Traceback" in failed["error"] and "in square" in failed["error"]
    assert "y" not in failed and failed["elapsed_s"] >= 0
    assert all(r["error"] is None for i, r in enumerate(rows) if i != 3)

    # Not retried by default ...
    again = run_tasks(tasks, taskfns.square, tmp_path / "s", workers=workers, progress=False)
    assert again == rows
    assert sum(call_counts(markers).values()) == 6
    # ... but retried on request, and the new result supersedes the failure.
    flag.unlink()
    retried = run_tasks(
        tasks, taskfns.square, tmp_path / "s", workers=workers, progress=False, retry_failed=True
    )
    assert retried[3]["status"] == "ok" and retried[3]["y"] == 9
    assert call_counts(markers)["t3"] == 2 and sum(call_counts(markers).values()) == 7
    assert RunStore(tmp_path / "s").done_ids() == {t.id for t in tasks}


def test_dead_worker_is_recorded_as_failed(tmp_path: Path) -> None:
    tasks = make_tasks(6)
    tasks[2] = Task("t2", {**tasks[2].payload, "crash": True})
    rows = run_tasks(tasks, taskfns.square, tmp_path, workers=2, progress=False)
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "ok", "ok", "ok"]
    assert rows[2]["error"].startswith("WorkerDied")
    assert [r.get("y") for r in rows] == [0, 1, None, 9, 16, 25]
    assert RunStore(tmp_path).done_ids(include_failed=True) == {t.id for t in tasks}


@pytest.mark.parametrize(
    ("fn", "message"),
    [
        (taskfns.not_a_dict, "TypeError: task function returned list"),
        (taskfns.unserialisable, "row not JSON-serialisable"),
    ],
)
def test_bad_rows_are_failures(tmp_path: Path, fn, message: str) -> None:
    rows = run_tasks(make_tasks(2), fn, tmp_path, workers=1, progress=False)
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert rows[0]["error"].startswith(message)
    assert RunStore(tmp_path).done_ids(include_failed=True) == {"t0", "t1"}


def test_reserved_keys_are_kept_by_engine(tmp_path: Path) -> None:
    (row,) = run_tasks(make_tasks(1), taskfns.collide, tmp_path, workers=1, progress=False)
    assert row["id"] == "t0" and row["status"] == "ok" and row["x"] == 0
    assert list(row)[:4] == ["id", "status", "error", "elapsed_s"]


def test_invalid_arguments(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="duplicate"):
        run_tasks([Task("a", {}), Task("a", {})], taskfns.square, tmp_path, progress=False)
    with pytest.raises(ValueError, match="workers"):
        run_tasks(make_tasks(1), taskfns.square, tmp_path, workers=0, progress=False)
    with pytest.raises(ExecutorError, match="top-level"):
        run_tasks(make_tasks(2), lambda p: {}, tmp_path, workers=2, progress=False)
    # A lambda is fine in-process.
    rows = run_tasks(make_tasks(2), lambda p: {"z": p["x"]}, tmp_path, workers=1, progress=False)
    assert [r["z"] for r in rows] == [0, 1]


# ------------------------------------------------------------------ backends


def test_pool_gives_same_rows_as_serial(tmp_path: Path) -> None:
    tasks = make_tasks(10)
    tasks[7] = Task("t7", {**tasks[7].payload, "fail": True})
    serial = run_tasks(tasks, taskfns.square, tmp_path / "a", workers=1, progress=False)
    pool = run_tasks(tasks, taskfns.square, tmp_path / "b", workers=2, progress=False)
    # Traceback frames differ between in-process and worker calls: compare the headline.
    for rows in (serial, pool):
        rows[7]["error"] = rows[7]["error"].splitlines()[0]
    assert strip_timing(pool) == strip_timing(serial)
    assert serial[1]["half"] == 0.5 and isinstance(serial[1]["half"], float)
    assert strip_timing(RunStore(tmp_path / "b").rows()) != []


def test_default_workers_uses_pool(tmp_path: Path, markers: Path) -> None:
    rows = run_tasks(make_tasks(3, markers), taskfns.square, tmp_path, progress=False)
    assert [r["y"] for r in rows] == [0, 1, 4]
    pids = {p.read_text() for p in markers.iterdir()}
    assert str(os.getpid()) not in pids


def test_pool_workers_leave_a_ctrl_c_to_the_sweep(tmp_path: Path, markers: Path) -> None:
    # A terminal's Ctrl-C reaches the workers too; the sweep's own process answers it. A
    # worker that raised it printed multiprocessing's traceback when idle (CI), and stopped
    # the sweep from inside a task.
    tasks = make_tasks(4, markers, sigint_self=True)
    try:
        rows = run_tasks(tasks, taskfns.square, tmp_path, workers=2, progress=False)
    except KeyboardInterrupt:
        pytest.fail("a worker's Ctrl-C stopped the sweep from inside a task")
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert [r["y"] for r in rows] == [0, 1, 4, 9]
    assert str(os.getpid()) not in {p.read_text() for p in markers.iterdir()}


# ------------------------------------------------------------------ progress


def test_progress_callback_sees_every_run(tmp_path: Path) -> None:
    updates: list[ProgressUpdate] = []
    tasks = make_tasks(5)
    tasks[1] = Task("t1", {**tasks[1].payload, "fail": True})
    run_tasks(tasks[:2], taskfns.square, tmp_path, workers=1, progress=updates.append)
    updates.clear()
    run_tasks(tasks, taskfns.square, tmp_path, workers=1, progress=updates.append)
    assert [u.done for u in updates] == [2, 3, 4, 5, 5]
    assert updates[0].resumed == 2 and updates[0].failed == 1
    assert updates[-1].finished and not any(u.finished for u in updates[:-1])
    assert all(u.total == 5 for u in updates)
    assert updates[-1].eta_s == 0.0


def test_progress_update_eta() -> None:
    u = ProgressUpdate(done=30, total=110, failed=0, resumed=10, elapsed_s=40.0)
    assert u.eta_s == pytest.approx(160.0)
    assert ProgressUpdate(5, 10, 0, 5, 3.0).eta_s != ProgressUpdate(5, 10, 0, 5, 3.0).eta_s


def test_format_duration() -> None:
    assert format_duration(5.4) == "0:05"
    assert format_duration(125) == "2:05"
    assert format_duration(3 * 3600 + 62) == "3:01:02"
    assert format_duration(float("nan")) == "?"


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class TTYStream(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_non_tty_throttles_lines() -> None:
    stream, clock = io.StringIO(), FakeClock()
    bar = ProgressBar(stream, interval_s=5.0, clock=clock)
    for done in range(11):
        clock.now = done * 1.0
        bar(ProgressUpdate(done, 10, done // 4, 0, clock.now, finished=done == 10))
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3  # t=0, t=5 and the final update
    assert lines[1] == "runs 5/10 | 1 failed | elapsed 0:05 | left ~0:05"
    assert lines[2].startswith("runs 10/10 | 2 failed") and "left ~0:00" in lines[2]
    assert "\r" not in stream.getvalue()


def test_progress_bar_tty_redraws_in_place() -> None:
    stream, clock = TTYStream(), FakeClock()
    bar = ProgressBar(stream, width=10, clock=clock)
    bar(ProgressUpdate(0, 4, 0, 0, 0.0))
    clock.now = 1.0
    bar(ProgressUpdate(2, 4, 1, 0, 1.0))
    clock.now = 2.0
    bar(ProgressUpdate(4, 4, 1, 0, 2.0, finished=True))
    out = stream.getvalue()
    assert out.count("\r") == 3 and out.endswith("\n") and out.count("\n") == 1
    assert "[#####.....] runs 2/4 | 1 failed" in out
    assert "[##########] runs 4/4" in out


def test_progress_true_writes_to_stderr(tmp_path: Path, capsys) -> None:
    run_tasks(make_tasks(2), taskfns.square, tmp_path, workers=1)
    err = capsys.readouterr().err
    assert "runs 2/2 | 0 failed" in err


# ------------------------------------------------------------------ dask


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory):
    """A real scheduler process and one worker process on loopback."""
    distributed = pytest.importorskip("distributed")
    logs = tmp_path_factory.mktemp("dask-logs")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(HERE), str(SRC), *filter(None, [env.get("PYTHONPATH")])]
    )
    procs = []
    try:
        with open(logs / "scheduler.log", "wb") as log:
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                     "127.0.0.1", "--port", str(port), "--no-dashboard"],
                    stdout=log, stderr=subprocess.STDOUT, env=env,
                )
            )  # fmt: skip
        with open(logs / "worker.log", "wb") as log:
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host",
                     "127.0.0.1", "--nthreads", "2", "--no-nanny", "--no-dashboard"],
                    stdout=log, stderr=subprocess.STDOUT, env=env, cwd=str(logs),
                )
            )  # fmt: skip
        deadline = time.monotonic() + 30
        while True:
            try:
                with distributed.Client(address, timeout=2, set_as_default=False) as client:
                    client.wait_for_workers(1, timeout=max(1, deadline - time.monotonic()))
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    logs_text = "".join(p.read_text() for p in logs.glob("*.log"))
                    pytest.fail(f"dask cluster did not start:\n{logs_text[-3000:]}")
                time.sleep(0.2)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_dask_scheduler_runs_tasks(tmp_path: Path, dask_scheduler: str, markers: Path) -> None:
    tasks = make_tasks(8, markers)
    tasks[5] = Task("t5", {**tasks[5].payload, "fail": True})
    first = run_tasks(
        tasks[:3], taskfns.square, tmp_path / "d", scheduler=dask_scheduler, progress=False
    )
    rows = run_tasks(
        tasks, taskfns.square, tmp_path / "d", scheduler=dask_scheduler, progress=False
    )
    serial = run_tasks(tasks, taskfns.square, tmp_path / "s", workers=1, progress=False)
    assert rows[:3] == first
    for r in (rows, serial):
        r[5]["error"] = r[5]["error"].splitlines()[0]
    assert strip_timing(rows) == strip_timing(serial)
    assert len(RunStore(tmp_path / "d").history()) == 8
    counts = call_counts(markers)  # 8 calls on the cluster + 8 serial ones here
    assert counts == {t.id: 2 for t in tasks}
    worker_pids = {p.read_text() for p in markers.iterdir()} - {str(os.getpid())}
    assert len(worker_pids) == 1


def test_dask_unreachable_scheduler(tmp_path: Path) -> None:
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.monotonic()
    with (
        dask.config.set({"distributed.comm.timeouts.connect": "1s"}),
        pytest.raises(ExecutorError, match="cannot reach a Dask scheduler") as info,
    ):
        run_tasks(make_tasks(2), taskfns.square, tmp_path, scheduler=address, progress=False)
    assert "\n" not in str(info.value)
    assert time.monotonic() - start < 15
    assert RunStore(tmp_path).rows() == []


def test_dask_missing_gives_clear_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` fail
    with pytest.raises(ExecutorError, match="needs dask.distributed"):
        run_tasks(make_tasks(1), taskfns.square, tmp_path, scheduler="tcp://127.0.0.1:1")
