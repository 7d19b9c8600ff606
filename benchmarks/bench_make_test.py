"""`make test` on fresh clones, run after run, optionally beside busy loops: issue 17's check
("passes 10 times in a row while two other processes keep both cores busy"). Writes
docs/results/make-test-runs.md (command, date, commit, load, each run's result, duration and
the tests that failed) after every run, so a stopped measurement keeps what it measured.

    python benchmarks/bench_make_test.py [--runs 10] [--busy 2] [--where DIR]

Each run clones the checkout's HEAD into a new folder under ``--where`` (default: the folder
that holds the checkout, so that a clone finds ``../shared/ardupilot`` as CI's checkout does;
elsewhere ``FLOCKING_ARDUCOPTER`` is set to this checkout's binary), runs ``make test`` there
(a new ``.venv`` each time: what CI does) and removes the clone unless ``--keep``.
``--busy K`` starts K ``python -c 'while True: pass'`` processes for the whole measurement.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from provenance import ROOT, busy_loops, commit, load

OUT = ROOT / "docs" / "results" / "make-test-runs.md"
#: pytest's summary of each step ("1869 passed, 4 skipped in 578.47s") and its failures
SUMMARY = re.compile(r"^=*\s*(\d+ (passed|failed).*) in [\d.]+s")
FAILURE = re.compile(r"^(FAILED|ERROR) (\S+)")


def ardupilot_env(where: Path) -> dict[str, str]:
    """The environment of a clone under ``where``: the ArduCopter binary named when the clone
    would not find it beside it."""
    env = dict(os.environ)
    beside = where / "shared" / "ardupilot" / "arducopter"
    ours = ROOT.parent / "shared" / "ardupilot" / "arducopter"
    if not beside.exists() and ours.exists() and "FLOCKING_ARDUCOPTER" not in env:
        env["FLOCKING_ARDUCOPTER"] = str(ours)
    return env


def one_run(k: int, where: Path, keep: bool) -> dict:
    """Clone HEAD into ``where``/make-test-run-``k`` and run ``make test`` there: exit code,
    wall time [s] (the clone and the install included), load before and after, each pytest
    step's summary and the failed tests."""
    clone = where / f"make-test-run-{k}"
    shutil.rmtree(clone, ignore_errors=True)
    before = load()
    t0 = time.perf_counter()
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    rev = ["git", "rev-parse", "--short", "HEAD"]
    cloned = subprocess.run(rev, cwd=clone, capture_output=True, text=True).stdout.strip()
    log = clone.with_suffix(".log")
    with open(log, "w") as fh:
        proc = subprocess.run(["make", "test"], cwd=clone, env=ardupilot_env(where),
                              stdout=fh, stderr=subprocess.STDOUT)  # fmt: skip
    wall = time.perf_counter() - t0
    steps, failed = [], []
    for line in log.read_text(errors="replace").splitlines():
        if m := SUMMARY.match(line.strip()):
            steps.append(m.group(1))
        elif m := FAILURE.match(line.strip()):
            failed.append(m.group(2))
    if not keep:
        shutil.rmtree(clone, ignore_errors=True)
    return {"code": proc.returncode, "wall": wall, "before": before, "after": load(),
            "commit": cloned,
            "steps": steps, "failed": failed, "log": str(log)}  # fmt: skip


def page(runs: list[dict], busy: int, started: str, argv: str) -> str:
    lines = [
        "# `make test` on fresh clones, run after run",
        "",
        f"Written by `python benchmarks/bench_make_test.py {argv}`".rstrip()
        + f" on {started} UTC (the script at commit {commit()}), on this 2-core machine"
        + (
            f", beside {busy} busy loop{'s' if busy != 1 else ''} (`python -c 'while True: pass'`)"
            if busy
            else ""
        )  # fmt: skip
        + ". Each run: a new clone of the commit, `make test` in it (a new `.venv`, the static "
        "checks, the in-process tests, the wall-clock ones, ArduPilot's, the documentation); "
        "the wall time includes the clone and the install.",
        "",
        "| run | commit cloned | load before / after (1, 5, 15 min) | make test | pytest steps | "
        "wall [min] |",
        "| ---: | --- | --- | --- | --- | ---: |",
    ]
    for k, r in enumerate(runs, 1):
        verdict = "passed" if r["code"] == 0 else f"failed (exit {r['code']})"
        lines.append(f"| {k} | {r['commit']} | {r['before']} / {r['after']} | {verdict} | "
                     f"{'; '.join(r['steps'])} | {r['wall'] / 60:.1f} |")  # fmt: skip
    lines.append("")
    bad = [(k, name) for k, r in enumerate(runs, 1) for name in r["failed"]]
    if bad:
        lines += ["Failures:", ""] + [f"- run {k}: `{name}`" for k, name in bad]
    elif all(r["code"] == 0 for r in runs):
        lines.append("`make test` passed in " + ("the one run." if len(runs) == 1 else
                     f"all {len(runs)} runs."))  # fmt: skip
    else:
        lines.append("A run failed outside pytest (see its log).")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="runs in a row (default 10)")
    ap.add_argument("--busy", type=int, default=2, help="busy loops beside them (default 2)")
    ap.add_argument("--where", type=Path, default=ROOT.parent, help="where the clones go")
    ap.add_argument("--keep", action="store_true", help="keep each clone")
    ap.add_argument("--out", type=Path, default=OUT, help=f"the page (default {OUT})")
    args = ap.parse_args()
    if args.runs < 1 or args.busy < 0:
        ap.error("--runs must be >= 1 and --busy >= 0")
    if not args.where.is_dir():
        ap.error(f"--where: {args.where} is not a folder")
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M")
    runs: list[dict] = []
    with busy_loops(args.busy):
        for k in range(args.runs):
            runs.append(one_run(k + 1, args.where, args.keep))
            r = runs[-1]
            print(
                f"run {k + 1}/{args.runs}: exit {r['code']}, {len(r['failed'])} failed, "
                f"{r['wall'] / 60:.1f} min (load {r['after']}); log {r['log']}",
                flush=True,
            )
            args.out.write_text(page(runs, args.busy, started, " ".join(sys.argv[1:])))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
