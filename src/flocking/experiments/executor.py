"""Run many independent tasks robustly: serially, in a process pool, or on Dask.

The engine is generic over a task function ``fn(payload) -> dict``; it knows
nothing about simulations. Each finished task is stored immediately in a
:class:`~flocking.experiments.store.RunStore`, so a sweep that is killed and
restarted skips what is already done and loses nothing.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import pickle
import signal
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures import CancelledError as FuturesCancelledError
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, NamedTuple

from flocking.base.errors import FlockingError
from flocking.experiments.progress import ProgressBar, ProgressUpdate
from flocking.experiments.store import RunStore

__all__ = ["ExecutorError", "Task", "TaskFn", "run_tasks"]

TaskFn = Callable[[dict[str, Any]], Mapping[str, Any]]
ProgressCallback = Callable[[ProgressUpdate], None]

RESERVED_KEYS = ("id", "status", "error", "elapsed_s")
_TRACEBACK_FRAMES = 3


class ExecutorError(FlockingError, RuntimeError):
    """The sweep cannot run (bad configuration, missing dask, unreachable cluster)."""


@dataclass(frozen=True)
class Task:
    """One unit of work.

    Attributes
    ----------
    id : str
        Unique, stable identifier (used to skip finished work on restart).
    payload : dict
        JSON-serialisable, picklable argument passed to the task function.
    """

    id: str
    payload: dict[str, Any]


class _Outcome(NamedTuple):
    """What a worker sends back for one task."""

    status: str
    row: dict[str, Any]
    error: str | None
    elapsed_s: float


def format_error(exc: BaseException) -> str:
    """Describe an exception: ``Type: message`` then the last traceback frames.

    Parameters
    ----------
    exc : BaseException

    Returns
    -------
    str
    """
    cls = type(exc)
    name = (
        cls.__qualname__ if cls.__module__ == "builtins" else f"{cls.__module__}.{cls.__qualname__}"
    )
    text = f"{name}: {exc}" if str(exc) else name
    frames = traceback.format_tb(exc.__traceback__)
    if frames:
        text += "\nTraceback (most recent call last, last frames):\n"
        text += "".join(frames[-_TRACEBACK_FRAMES:]).rstrip("\n")
    return text


def _failure(error: str, elapsed_s: float = 0.0) -> _Outcome:
    return _Outcome("failed", {}, error, elapsed_s)


def _call(fn: TaskFn, payload: dict[str, Any]) -> _Outcome:
    """Run one task, turning any ``Exception`` into a failed outcome.

    ``KeyboardInterrupt`` and ``SystemExit`` propagate (they stop the sweep).
    """
    start = time.perf_counter()
    try:
        row = fn(payload)
        if not isinstance(row, Mapping):
            raise TypeError(f"task function returned {type(row).__name__}, expected a dict")
        row = dict(row)
    except Exception as exc:  # a failing task must not stop the sweep
        return _failure(format_error(exc), time.perf_counter() - start)
    return _Outcome("ok", row, None, time.perf_counter() - start)


def _make_row(task_id: str, outcome: _Outcome) -> dict[str, Any]:
    row = {"id": task_id, "status": outcome.status, "error": outcome.error}
    row["elapsed_s"] = outcome.elapsed_s
    for key, value in outcome.row.items():
        if key not in RESERVED_KEYS:  # the engine's bookkeeping fields win
            row[key] = value
    return row


class _Tracker:
    """Counts results and forwards :class:`ProgressUpdate` to the callback."""

    def __init__(self, total: int, resumed: int, failed: int, callback: ProgressCallback | None):
        self.total = total
        self.resumed = resumed
        self.done = resumed
        self.failed = failed
        self.callback = callback
        self.start = time.monotonic()

    def report(self, *, finished: bool = False) -> None:
        if self.callback is None:
            return
        self.callback(
            ProgressUpdate(
                done=self.done,
                total=self.total,
                failed=self.failed,
                resumed=self.resumed,
                elapsed_s=time.monotonic() - self.start,
                finished=finished,
            )
        )

    def step(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        self.report()


def _check_tasks(tasks: list[Task]) -> None:
    seen: set[str] = set()
    for task in tasks:
        if not isinstance(task, Task):
            raise TypeError(f"expected Task, got {type(task).__name__}")
        if not isinstance(task.id, str) or not task.id:
            raise ValueError(f"task id must be a non-empty str, got {task.id!r}")
        if task.id in seen:
            raise ValueError(f"duplicate task id {task.id!r}")
        seen.add(task.id)


def _resolve_progress(progress: bool | ProgressCallback | None) -> ProgressCallback | None:
    if progress is True:
        return ProgressBar()
    if progress is False or progress is None:
        return None
    if callable(progress):
        return progress
    raise TypeError("progress must be a bool or a callable taking a ProgressUpdate")


def _check_picklable(fn: TaskFn) -> None:
    try:
        pickle.dumps(fn)
    except Exception as exc:
        raise ExecutorError(
            f"task function {fn!r} cannot be sent to worker processes ({exc}); "
            "use a top-level importable function, or workers=1"
        ) from None


def run_tasks(
    tasks: Iterable[Task],
    fn: TaskFn,
    store: RunStore | str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool | ProgressCallback = True,
    retry_failed: bool = False,
    rerun: Iterable[str] = (),
    row_defaults: Callable[[Task], Mapping[str, Any]] | None = None,
) -> list[dict[str, Any]]:
    """Run every task not yet stored, storing each result as soon as it ends.

    Parameters
    ----------
    tasks : iterable of Task
        Tasks with unique ids.
    fn : callable
        Top-level importable ``fn(payload: dict) -> dict`` returning a flat,
        JSON-serialisable row. It should be idempotent: after a worker crash the
        tasks that were running alongside are run again, one per process, to find
        the culprit.
    store : RunStore or path
        Where results go (``runs.jsonl`` in that directory).
    workers : int, optional
        Number of worker processes; default ``os.cpu_count()``. ``1`` runs
        in-process, serially (for debugging; the payload is deep-copied first).
        Ignored when ``scheduler`` is given.
    scheduler : str, optional
        Address of a Dask distributed scheduler, e.g. ``"tcp://10.0.0.5:8786"``.
        Requires ``dask[distributed]``; workers must be able to import
        ``flocking`` and ``fn``.
    progress : bool or callable, default True
        True draws a progress bar on stderr; a callable receives a
        :class:`~flocking.experiments.progress.ProgressUpdate` after every run.
    retry_failed : bool, default False
        Also rerun tasks whose stored status is ``"failed"``.
    rerun : iterable of str, optional
        Ids to run again whatever their stored row says (e.g. rows a caller found unusable).
    row_defaults : callable, optional
        ``row_defaults(task)`` gives columns stored with the task's row where the row has no
        such key, e.g. its labels on the row of a task that raised.

    Returns
    -------
    list of dict
        One row per task, in task order (previously stored and new):
        ``{"id", "status": "ok" | "failed", "error", "elapsed_s", **row}``. Keys
        of the task's row that collide with these four are dropped.

    Raises
    ------
    ValueError
        Duplicate or invalid task ids, or ``workers < 1``.
    ExecutorError
        ``fn`` cannot be pickled for a process pool, dask is not installed, or
        the scheduler cannot be reached / the cluster drops the runs.

    Notes
    -----
    A task that raises is stored as failed with ``Type: message`` and the last
    traceback frames; the sweep goes on. A worker process that dies (segfault,
    ``os._exit``) is stored as failed too. ``KeyboardInterrupt`` stops the sweep;
    everything finished so far is already stored.
    """
    tasks = list(tasks)
    _check_tasks(tasks)
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive int, got {workers!r}")
    if not isinstance(store, RunStore):
        store = RunStore(store)
    callback = _resolve_progress(progress)

    stored = store.rows_by_id()
    skip_status = {"ok"} if retry_failed else {"ok", "failed"}
    forced = set(rerun)
    results: dict[str, dict[str, Any]] = {}
    pending: list[Task] = []
    for task in tasks:
        row = stored.get(task.id)
        if row is not None and row.get("status") in skip_status and task.id not in forced:
            results[task.id] = row
        else:
            pending.append(task)
    resumed_failed = sum(1 for row in results.values() if row.get("status") != "ok")
    tracker = _Tracker(len(tasks), len(results), resumed_failed, callback)

    def record(task: Task, outcome: _Outcome) -> None:
        row = _make_row(task.id, outcome)
        if row_defaults is not None:
            for key, value in row_defaults(task).items():
                if key not in RESERVED_KEYS:
                    row.setdefault(key, value)
        try:
            store.append(row)
        except (TypeError, ValueError) as exc:
            row = _make_row(
                task.id, _failure(f"row not JSON-serialisable: {exc}", outcome.elapsed_s)
            )
            store.append(row)
        results[task.id] = row
        tracker.step(row["status"] != "ok")

    tracker.report()
    try:
        if pending:
            if scheduler is not None:
                _run_dask(pending, fn, scheduler, record)
            else:
                n_workers = min(workers or os.cpu_count() or 1, len(pending))
                if n_workers == 1 and workers == 1:
                    _run_serial(pending, fn, record)
                else:
                    _check_picklable(fn)
                    _run_pool(pending, fn, n_workers, record)
    finally:
        tracker.report(finished=True)
    return [results[task.id] for task in tasks]


# --------------------------------------------------------------------------- backends

Record = Callable[[Task, _Outcome], None]


def _run_serial(pending: list[Task], fn: TaskFn, record: Record) -> None:
    for task in pending:
        record(task, _call(fn, copy.deepcopy(task.payload)))


def _died(exc: BaseException) -> str:
    return f"WorkerDied: the worker process died while running this task ({exc})"


def _run_pool(pending: list[Task], fn: TaskFn, n_workers: int, record: Record) -> None:
    """Process-pool backend that survives worker deaths.

    When the pool breaks, the tasks that were in flight are rerun one at a time,
    each in a fresh single-worker pool: the ones that die again are recorded as
    failed, the innocent bystanders complete normally. Then a new pool carries on.
    """
    queue = deque(pending)
    while queue:
        before = len(queue)
        suspects = _run_pool_until_broken(queue, fn, n_workers, record)
        if not suspects and len(queue) == before:
            raise ExecutorError("the process pool broke before running any task")
        for task in suspects:
            _run_isolated(task, fn, record)


def _worker_ignores_interrupts() -> None:
    """A pool worker's initializer: a Ctrl-C goes to the terminal's whole process group, and
    the sweep's own process answers it (it stops the workers, and runs in flight run again on
    restart). A worker left with the interrupt would print multiprocessing's traceback when it
    came between two tasks (seen in CI: "Process ForkProcess-1: Traceback ...")."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _new_pool(n_workers: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=n_workers, initializer=_worker_ignores_interrupts)


def _shutdown(pool: ProcessPoolExecutor, *, graceful: bool) -> None:
    if graceful:
        pool.shutdown(wait=True, cancel_futures=True)
        return
    # Interrupted or failing: do not wait for the runs in flight (they are not
    # stored and run again on restart); stop the workers now.
    terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
    if callable(terminate):
        terminate()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())  # Python < 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()


def _run_pool_until_broken(
    queue: deque[Task], fn: TaskFn, n_workers: int, record: Record
) -> list[Task]:
    """Drain ``queue`` through one pool; return the in-flight tasks if it breaks."""
    pool = _new_pool(n_workers)
    inflight: dict[Any, Task] = {}
    broken: list[Task] = []
    pool_broken = False
    graceful = False
    try:
        while queue or inflight:
            while queue and not pool_broken and len(inflight) < 2 * n_workers:
                task = queue.popleft()
                try:
                    future = pool.submit(_call, fn, task.payload)
                except BrokenProcessPool:
                    queue.appendleft(task)
                    pool_broken = True
                    break
                inflight[future] = task
            if not inflight:
                break
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            for future in done:
                task = inflight.pop(future)
                try:
                    outcome = future.result()
                except BrokenProcessPool:
                    pool_broken = True
                    broken.append(task)
                    continue
                except FuturesCancelledError:
                    queue.appendleft(task)
                    continue
                except Exception as exc:  # e.g. the payload or the row failed to pickle
                    outcome = _failure(format_error(exc))
                record(task, outcome)
        graceful = True
    finally:
        _shutdown(pool, graceful=graceful)
    return broken


def _run_isolated(task: Task, fn: TaskFn, record: Record) -> None:
    pool = _new_pool(1)
    graceful = False
    try:
        future = pool.submit(_call, fn, task.payload)
        try:
            outcome = future.result()
        except BrokenProcessPool as exc:
            outcome = _failure(_died(exc))
        except Exception as exc:
            outcome = _failure(format_error(exc))
        graceful = True
    finally:
        _shutdown(pool, graceful=graceful)
    record(task, outcome)


def _dask_key(fn: TaskFn, task: Task) -> str:
    """Deterministic Dask key: task id plus a digest of the function and payload."""
    name = f"{getattr(fn, '__module__', '')}.{getattr(fn, '__qualname__', repr(fn))}"
    blob = json.dumps(task.payload, sort_keys=True, default=repr) + "\0" + name
    digest = hashlib.sha1(blob.encode("utf-8"), usedforsecurity=False).hexdigest()[:12]
    return f"flocking-run-{task.id}-{digest}"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


CONNECT_TIMEOUT_S = 5.0
_SCHEMES = ("tcp", "tls", "ws", "wss")


def check_scheduler_address(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse an address that is not ``SCHEME://HOST:PORT`` or that nobody listens on.

    A plain TCP connect with a short timeout, so a wrong address fails in seconds, not after
    Dask's own retries.

    Raises
    ------
    ExecutorError
    """
    import socket
    from urllib.parse import urlsplit

    shape = "expected SCHEME://HOST:PORT with SCHEME one of " + ", ".join(_SCHEMES)
    if not isinstance(address, str) or "://" not in address:
        raise ExecutorError(f"--scheduler {address!r}: {shape}")
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError as exc:
        raise ExecutorError(f"--scheduler {address!r}: {shape} ({exc})") from None
    if parts.scheme not in _SCHEMES or not parts.hostname or port is None:
        raise ExecutorError(f"--scheduler {address!r}: {shape}")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ExecutorError(f"--scheduler {address!r}: {shape}")
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ExecutorError(
            f"--scheduler {address}: cannot reach a Dask scheduler there ({reason})"
        ) from None
    _probe_dask(address, timeout_s)


def _probe_dask(address: str, timeout_s: float) -> None:
    """Ask ``address`` for its identity; refuse unless a Dask scheduler answers in time."""
    import asyncio

    try:
        from distributed.comm import connect
    except ImportError:
        return  # the caller reports the missing extra

    async def identity() -> Any:
        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(identity(), 2 * timeout_s))
    except (Exception, MemoryError) as exc:
        raise ExecutorError(
            f"--scheduler {address}: no Dask scheduler answers there ({_first_line(exc)})"
        ) from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise ExecutorError(f"--scheduler {address}: what answers there is not a Dask scheduler")


def _run_dask(pending: list[Task], fn: TaskFn, address: str, record: Record) -> None:
    try:
        import distributed
    except ImportError:
        raise ExecutorError(
            "scheduler= needs dask.distributed: pip install 'flocking[distributed]'"
        ) from None
    check_scheduler_address(address)
    try:
        client = distributed.Client(address, set_as_default=False, timeout=CONNECT_TIMEOUT_S)
    except Exception as exc:
        raise ExecutorError(
            f"cannot reach Dask scheduler at {address}: {_first_line(exc)}"
        ) from None
    futures: dict[str, Task] = {}
    remaining: dict[str, Any] = {}
    try:
        for task in pending:
            key = _dask_key(fn, task)
            future = client.submit(_call, fn, task.payload, key=key, pure=False)
            futures[future.key] = task
            remaining[future.key] = future
        for future in distributed.as_completed(list(remaining.values()), loop=client.loop):
            task = futures[future.key]
            try:
                outcome = future.result()
            except FuturesCancelledError as exc:
                raise ExecutorError(
                    f"Dask cluster at {address} dropped run {task.id!r} ({_first_line(exc)}); "
                    "rerun the sweep to resume"
                ) from None
            except Exception as exc:  # e.g. KilledWorker: the worker died repeatedly
                outcome = _failure(format_error(exc))
            record(task, outcome)
            del remaining[future.key]
            future.release()
    finally:
        if remaining:
            with contextlib.suppress(Exception):  # best effort while shutting down
                client.cancel(list(remaining.values()))
        client.close()
