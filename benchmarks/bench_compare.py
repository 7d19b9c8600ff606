"""Wall time of ``flocking compare`` over the default suite (issue 23), with the compiled step
loop and with the previous (Python) loop, measured the same way: a fresh output folder, the
given number of seeds and worker processes, ``FLOCKING_LOOP`` set for the whole run.

Run: ``.venv/bin/python benchmarks/bench_compare.py [--seeds 10] [--workers 2]
[--loops compiled,python] [--out docs/results/speed-compare.md]``. The numba cache is warmed
by a one-run compare first, so compilation is not timed. Writes the table with the command, the
date, the commit and the load average before and after each row.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shutil
import subprocess
import sys
import tempfile
import time

from provenance import commit, load

HERE = os.path.dirname(os.path.abspath(__file__))


def flocking_cmd() -> list[str]:
    exe = os.path.join(os.path.dirname(sys.executable), "flocking")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "flocking"]


def timed_compare(loop: str, seeds: int, workers: int, extra: list[str]) -> tuple[float, int]:
    env = {**os.environ, "FLOCKING_LOOP": loop}
    folder = tempfile.mkdtemp(prefix=f"bench-compare-{loop}-")
    try:
        cmd = [*flocking_cmd(), "compare", "--seeds", str(seeds), "--workers", str(workers)]
        cmd += ["--quiet", "--out", os.path.join(folder, "out"), *extra]
        t0 = time.perf_counter()
        out = subprocess.run(cmd, env=env, capture_output=True, text=True)
        elapsed = time.perf_counter() - t0
        if out.returncode != 0:
            sys.stderr.write(out.stderr)
            raise SystemExit(f"compare failed with FLOCKING_LOOP={loop}")
        runs = 0
        jsonl = os.path.join(folder, "out", "runs.jsonl")
        if os.path.exists(jsonl):
            with open(jsonl) as f:
                runs = sum(1 for line in f if line.strip())
        return elapsed, runs
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def write_table(args, argv, rows) -> None:
    lines = [
        "# `flocking compare` wall time: compiled loop vs the previous loop",
        "",
        f"Measured {dt.datetime.now().isoformat(timespec='minutes')} at commit `{commit()}` "
        f"on {os.cpu_count()} cores (shared with other sessions: see the load averages).",
        "",
        "    " + " ".join(["python benchmarks/bench_compare.py", *(argv or sys.argv[1:])]),
        "",
        f"Each row: `FLOCKING_LOOP=<loop> flocking compare --seeds {args.seeds} "
        f"--workers {args.workers} --quiet --out <fresh folder>`"
        + (f" {' '.join(args.scenarios)}" if args.scenarios else " (the default suite)")
        + ". Target (issue 23): at most 90 s with 10 seeds on 2 cores, on a quiet machine.",
        "",
        "| loop | wall s | runs | load before | load after |",
        "|---|---:|---:|---|---|",
    ]
    for loop, elapsed, runs, before, after in rows:
        lines.append(f"| {loop} | {elapsed:.1f} | {runs} | {before} | {after} |")
    text = "\n".join(lines) + "\n"
    with open(args.out, "w") as f:
        f.write(text)
    print(text, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--loops", default="compiled,python")
    default_out = os.path.join(HERE, "..", "docs", "results", "speed-compare.md")
    ap.add_argument("--out", default=default_out)
    ap.add_argument("scenarios", nargs="*", help="default: the suite")
    args = ap.parse_args(argv)
    timed_compare("compiled", 1, 1, args.scenarios[:1] or ["door"])  # warm the numba cache
    rows: list[tuple[str, float, int, str, str]] = []
    for loop in args.loops.split(","):
        before = load()
        elapsed, runs = timed_compare(loop, args.seeds, args.workers, args.scenarios)
        rows.append((loop, elapsed, runs, before, load()))
        print(f"{loop}: {elapsed:.1f} s, {runs} runs", flush=True)
        write_table(args, argv, rows)  # after every row: a long run leaves what it measured
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
