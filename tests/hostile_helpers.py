"""Shared by the hostile-input and interrupt tests: run the CLI, check refusals and folders."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

SRC = str(Path(__file__).resolve().parents[1] / "src")


def env() -> dict[str, str]:
    path = os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, "PYTHONWARNINGS": "ignore"}


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "flocking.cli", *args]


def cli(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(command(*args), capture_output=True, text=True, cwd=cwd, env=env(),
                          timeout=timeout)  # fmt: skip


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its size and mtime (to see that nothing changed)."""
    out = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        out[str(p.relative_to(root))] = (st.st_size if p.is_file() else -1, st.st_mtime_ns)
    return out


def assert_refused(res: subprocess.CompletedProcess, *needles: str) -> str:
    """Exit code 2, no traceback, exactly one line on stderr with the common prefix."""
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("flocking: error: "), lines[0]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def assert_whole(folder: Path) -> list[str]:
    """Every visible file of ``folder`` (recursively) parses as what its suffix says."""
    import json
    import tomllib

    from PIL import Image

    checked = []
    for p in sorted(folder.rglob("*")):
        if not p.is_file() or p.name.startswith("."):
            continue
        if p.suffix == ".npz":
            with np.load(p) as z:
                for k in z.files:
                    z[k]
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".jsonl":
            lines = p.read_bytes().split(b"\n")
            for line in lines[:-1]:  # every complete line is strict JSON
                if line.strip():
                    json.loads(line, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
        elif p.suffix == ".toml":
            tomllib.loads(p.read_text())
        elif p.suffix in (".png", ".gif"):
            with Image.open(p) as im:
                im.load()
        checked.append(str(p.relative_to(folder)))
    return checked


def temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if ".tmp" in p.name]


_DRIVER = r"""
import io, json, os, sys, traceback
import flocking.cli
from flocking.base.errors import user_errors
user_errors()  # import what a refusal needs once, before forking
import flocking.scenarios.resolve, flocking.scenarios.validate, flocking.experiments.compare  # noqa
try:  # the vehicle side's imports too (pymavlink), when the extra is installed
    import flocking.sitl.cli, flocking.sitl.sim_vehicle, flocking.gcs.mission_file  # noqa
    import flocking.gcs.station, flocking.sitl.param_store  # noqa
except ImportError:
    pass
import signal
import matplotlib  # noqa: E402 (the commands that draw select Agg: pay the import once)
matplotlib.use("Agg")
import flocking.runs.cli, flocking.localization.cli, flocking.formation.builtin_scenarios  # noqa
for line in sys.stdin:
    req = json.loads(line)
    out_path, err_path = req["stdout"], req["stderr"]
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.chdir(req["cwd"])
            for fd, path in ((1, out_path), (2, err_path)):
                f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                os.dup2(f, fd)
                os.close(f)
            sys.stdin = open(os.devnull)
            sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), write_through=True)
            sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), write_through=True)
            signal.alarm(int(req.get("timeout", 60)))  # no command may hang a test
            sys.argv = ["flocking", *req["argv"]]
            code = flocking.cli.main(req["argv"])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        except BaseException:
            traceback.print_exc()
            code = 1
        finally:
            try:
                sys.stdout.flush(); sys.stderr.flush()
            finally:
                os._exit(code)
    _, status = os.waitpid(pid, 0)
    print(json.dumps({"rc": os.waitstatus_to_exitcode(status)}), flush=True)
"""


class WarmCLI:
    """``flocking`` commands in processes forked from one warm interpreter (fast, isolated).

    Each command still runs in its own process (exit code, stdout and stderr are its own), but
    the imports are paid once: a refusal takes milliseconds instead of a cold start.
    """

    def __init__(self, scratch: Path) -> None:
        self.scratch = scratch
        self.proc = subprocess.Popen([sys.executable, "-c", _DRIVER], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env())  # fmt: skip
        self.n = 0

    def __call__(self, *args: str, cwd: Path, timeout: int = 60) -> subprocess.CompletedProcess:
        """Run ``flocking ARGS`` in ``cwd``; killed (SIGALRM) after ``timeout`` [s]."""
        import json

        self.n += 1
        out, err = self.scratch / f"{self.n}.out", self.scratch / f"{self.n}.err"
        req = {"argv": list(args), "cwd": str(cwd), "stdout": str(out), "stderr": str(err),
               "timeout": timeout}  # fmt: skip
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        reply = json.loads(self.proc.stdout.readline())
        return subprocess.CompletedProcess(list(args), reply["rc"], out.read_text(),
                                           err.read_text())  # fmt: skip

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)
