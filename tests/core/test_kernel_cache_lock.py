"""numba's on-disk cache stays right when processes compile one kernel at once.

Without the lock (numba issues 4807, 10128) processes that compile different signatures of one
function together overwrite each other's index entries: signatures go missing from the cache,
or one signature's code is loaded for another (wrong numbers or a segfault). And a kernel that
another kernel calls has no cache of its own: a caller compiled now that links a callee loaded
from the cache is saved broken, and the next process to load it crashed.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import subprocess
import sys

import pytest

pytest.importorskip("numba")

SOURCE = """from flocking.core.compiled import kernel

@kernel
def twice_plus_one(x):
    return x * 2 + 1
"""
#: how long the first process waits, holding the old index, for the second one to save
PAUSE = 5.0


def _cache_file(root: str, name: str):
    sys.path.insert(0, root)
    mod = importlib.import_module(name)
    return mod.twice_plus_one, mod.twice_plus_one._cache._cache_file


def _first(root: str, name: str, has_read, second_saved) -> None:
    """Compile the int signature; pause in its save, after reading the index."""
    f, cache_file = _cache_file(root, name)
    read, save = cache_file._load_index, cache_file.save
    saving = []

    def read_then_pause():
        index = read()
        if saving:  # the save's read, not the lookup before compiling
            has_read.set()
            second_saved.wait(PAUSE)  # without the lock the second saves meanwhile
        return index

    def save_noting(*args):
        saving.append(True)
        return save(*args)

    cache_file._load_index = read_then_pause
    cache_file.save = save_noting
    f(1)


def _second(root: str, name: str, has_read, second_saved) -> None:
    """Once the first holds the old index, compile the float signature and save it."""
    f, cache_file = _cache_file(root, name)
    write = cache_file._save_index

    def write_then_tell(overloads):
        write(overloads)
        second_saved.set()

    cache_file._save_index = write_then_tell
    has_read.wait(120)
    f(1.5)


def _from_cache(root: str, name: str, out) -> None:
    f, _ = _cache_file(root, name)
    wrong = [x for x in (1, 1.5) if f(x) != x * 2 + 1]
    out.put((sum(f.stats.cache_hits.values()), wrong))


def _run(ctx, *procs):
    for p in procs:
        p.start()
    for p in procs:
        p.join(180)
    return [p.exitcode for p in procs]


def test_two_processes_saving_one_kernel_at_once_keep_both_signatures(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    (tmp_path / "kernels_twice.py").write_text(SOURCE)
    root, name = str(tmp_path), "kernels_twice"
    has_read, second_saved = ctx.Event(), ctx.Event()
    args = (root, name, has_read, second_saved)
    assert _run(ctx, ctx.Process(target=_first, args=args),
                ctx.Process(target=_second, args=args)) == [0, 0]  # fmt: skip
    out = ctx.Queue()
    assert _run(ctx, ctx.Process(target=_from_cache, args=(root, name, out))) == [0], (
        "loading the cache crashed"
    )
    hits, wrong = out.get(timeout=10)
    assert wrong == [], "a signature was loaded with the other's code"
    assert hits == 2, "a signature's cache entry was lost (overwritten by the other process)"


KERNEL_MODULES = [
    "flocking.core.kernels",
    "flocking.algorithms.kernels.pairs",
    "flocking.algorithms.kernels.fmoa_kernel",
    "flocking.algorithms.kernels.safety_kernel",
    "flocking.algorithms.kernels.loop_kernel",
    "flocking.algorithms.kernels.parallel_kernel",
    "flocking.quad.physics_kernel",
    "flocking.quad.cascade_kernel",
]


def _dispatchers():
    from numba.core.registry import CPUDispatcher

    for mod_name in KERNEL_MODULES:
        mod = importlib.import_module(mod_name)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                yield mod_name, attr, obj


def _disk_cached(dispatcher) -> bool:
    from numba.core.caching import NullCache

    return not isinstance(dispatcher._cache, NullCache)


def test_every_kernel_of_the_package_is_under_the_lock():
    found = inner = 0
    for mod_name, attr, obj in _dispatchers():
        if obj.__module__ != mod_name:
            continue
        if not _disk_cached(obj):  # flocking.core.compiled.inner_kernel: compiled into callers
            inner += 1
            continue
        found += 1
        assert getattr(obj._cache._cache_file, "_flocking_locked", False), (
            f"{mod_name}.{attr} is compiled without flocking.core.compiled.kernel"
        )
    assert found > 15 and inner > 15


def test_no_kernel_calls_a_kernel_that_has_its_own_disk_cache():
    """A caller compiled now that links a callee loaded from the cache is saved broken (see
    flocking.core.compiled.inner_kernel and the three-process case below)."""
    from numba.core.registry import CPUDispatcher

    offenders = []
    for mod_name, attr, obj in _dispatchers():
        for name in obj.py_func.__code__.co_names:
            callee = obj.py_func.__globals__.get(name)
            if not isinstance(callee, CPUDispatcher):
                continue
            if callee.targetoptions.get("inline") == "always":
                continue  # inlined into the caller's IR: nothing is linked
            if _disk_cached(callee):
                offenders.append(f"{mod_name}.{attr} -> {name}")
    assert not offenders, offenders


CHILD = """
import sys, pathlib
sys.path.insert(0, sys.argv[1])
import kernels_alone
pathlib.Path(sys.argv[2], "calling").touch()
kernels_alone.twice_plus_one(2.5)  # compiles: waits for the lock
pathlib.Path(sys.argv[2], "compiled").touch()
"""


def test_a_process_waits_to_compile_while_another_compiles(tmp_path):
    import fcntl
    import os
    import subprocess
    import time

    (tmp_path / "kernels_alone.py").write_text(SOURCE)
    cache = tmp_path / "cache"
    cache.mkdir()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    fd = os.open(cache / "flocking-compile.lock", os.O_WRONLY | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as a process compiling
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path), str(tmp_path)], env=env)
    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "calling").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert (tmp_path / "calling").exists() and child.poll() is None
        time.sleep(3.0)  # a compilation of this function takes well under that
        assert not (tmp_path / "compiled").exists(), "it compiled while another process did"
    finally:
        os.close(fd)  # the other compilation ends
    assert child.wait(120) == 0 and (tmp_path / "compiled").exists()


LOOP_RUN = """
import numpy as np
import flocking.engine.compiled_loop as cl
from flocking.algorithms import FMOA
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

vec = cl._vec
def target_array(x, dim):  # read-only or writeable: two signatures of the loop kernel
    a = np.array(vec(x, dim))
    a.setflags(write={writeable})
    return a
cl._vec = target_array
rng = np.random.default_rng(2)
q, p = rng.uniform(0.0, 20.0, (12, 2)), rng.normal(0.0, 1.0, (12, 2))
obstacles = Obstacles.from_lists(2, [([30.0, 30.0], 3.0)], [])
world = World(obstacles, Target(np.full(2, 60.0), np.zeros(2)))
cfg = SimConfig(dt=0.05, duration=0.5, record_every=5)
traj = simulate(FMOA(backend="numba"), SwarmState(0.0, q, p), world, cfg, loop="compiled")
print(repr(traj.q[-1].sum()))
"""


@pytest.mark.slow
def test_a_second_signature_of_the_loop_kernel_loads_in_the_next_process(tmp_path):
    """One process compiles the loop kernel for read-only target arrays, the next for writeable
    ones (its helpers then come from the cache), the third loads that: it crashed (-11)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}

    def run(read_only: bool) -> subprocess.CompletedProcess:
        code = LOOP_RUN.format(writeable=not read_only)
        return subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False
        )

    runs = [run(True), run(False), run(False)]
    assert [r.returncode for r in runs] == [0, 0, 0], runs[-1].stderr[-2000:]
    assert len({r.stdout for r in runs}) == 1
