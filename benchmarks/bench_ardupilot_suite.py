"""The ArduPilot step of `make test` (every test marked `ardupilot`: real ArduCopter SITL) run
several times in a row, optionally beside busy loops that keep cores loaded; writes
docs/results/ardupilot-suite.md (command, date, commit, load, each run's result and duration,
the tests that failed and why).

    PYTHONPATH=src python benchmarks/bench_ardupilot_suite.py [--runs 3] [--busy 2]

``--busy K`` starts K ``python -c 'while True: pass'`` processes for the whole measurement (the
load issue 17 names for its ten-run check). Each run is
``python -m pytest -q -p no:xdist -m ardupilot tests`` from the checkout's root, as
`make test` runs it.
"""

from __future__ import annotations

import argparse
import datetime as dt
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

from provenance import ROOT, busy_loops, commit, load

OUT = ROOT / "docs" / "results" / "ardupilot-suite.md"


def one_run(junit: Path) -> dict:
    """One run of the step: its exit code, wall time [s], load before/after and the failures
    (test id, first line of the message) read from its JUnit XML."""
    before = load()
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
           "-m", "ardupilot", "tests", f"--junitxml={junit}"]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    passed, failed = 0, []
    if junit.is_file():
        for case in ET.parse(junit).getroot().iter("testcase"):
            bad = case.find("failure")
            bad = bad if bad is not None else case.find("error")
            if bad is not None:
                name = f"{case.get('classname', '').rsplit('.', 1)[-1]}::{case.get('name')}"
                text = (bad.get("message") or "").strip().splitlines()
                failed.append((name, text[0][:200] if text else ""))
            elif case.find("skipped") is None:
                passed += 1
    tail = proc.stdout.strip().splitlines()[-1:] if proc.returncode not in (0, 1) else []
    return {"code": proc.returncode, "wall": wall, "before": before, "after": load(),
            "passed": passed, "failed": failed, "tail": tail}  # fmt: skip


def page(runs: list[dict], busy: int, started: str) -> str:
    argv = " ".join(sys.argv[1:])
    lines = [
        "# The ArduPilot tests, run after run",
        "",
        f"Written by `PYTHONPATH=src python benchmarks/bench_ardupilot_suite.py {argv}`".rstrip()
        + f" on {started} UTC, commit {commit()}, on this 2-core machine"
        + (
            f", beside {busy} busy loop{'s' if busy != 1 else ''} (`python -c 'while True: pass'`)"
            if busy
            else ""
        )
        + ".",  # fmt: skip
        "Each run is `make test`'s ArduPilot step: `python -m pytest -q -p no:xdist -m ardupilot"
        " tests` (every test that needs the ArduCopter SITL binary, on the wall clock: ArduPilot"
        " runs its own clock at `--speedup`).",
        "",
        "| run | load average before / after (1, 5, 15 min) | passed | failed | wall [s] |",
        "| ---: | --- | ---: | ---: | ---: |",
    ]
    for k, r in enumerate(runs, 1):
        lines.append(f"| {k} | {r['before']} / {r['after']} | {r['passed']} | "
                     f"{len(r['failed'])} | {r['wall']:.0f} |")  # fmt: skip
    bad = [(k, f) for k, r in enumerate(runs, 1) for f in r["failed"]]
    broken = [(k, r) for k, r in enumerate(runs, 1) if r["code"] not in (0, 1)]
    lines.append("")
    if bad or broken:
        lines.append("Failures:")
        lines.append("")
        for k, (name, why) in bad:
            lines.append(f"- run {k}: `{name}`: {why}")
        for k, r in broken:
            lines.append(f"- run {k}: pytest exit code {r['code']} {' '.join(r['tail'])}")
    else:
        lines.append(f"Every test passed in all {len(runs)} runs.")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs in a row (default 3)")
    ap.add_argument("--busy", type=int, default=0, help="busy loops beside them (default 0)")
    ap.add_argument("--out", type=Path, default=OUT, help=f"the page (default {OUT})")
    args = ap.parse_args()
    if args.runs < 1 or args.busy < 0:
        ap.error("--runs must be >= 1 and --busy >= 0")
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M")
    runs: list[dict] = []
    with busy_loops(args.busy), tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            runs.append(one_run(Path(tmp) / f"run{k}.xml"))
            r = runs[-1]
            print(f"run {k + 1}/{args.runs}: {r['passed']} passed, {len(r['failed'])} "
                  f"failed, {r['wall']:.0f} s (load {r['after']})", flush=True)  # fmt: skip
            args.out.write_text(page(runs, args.busy, started))  # each run kept at once
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
