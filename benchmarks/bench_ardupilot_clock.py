"""The station's two clocks on six ArduCopter SITL instances that fall behind their --speedup:
the built-in `six-arducopter` mission flown with `station.clock = "wall"` and `"vehicles"`,
alternately, each on a fresh fleet, beside busy loops of a higher CPU priority from the
takeoff on (another tenant's load: SITL then runs slower than --speedup); writes
docs/results/ardupilot-clock.md (command, date, commit).

    PYTHONPATH=src python benchmarks/bench_ardupilot_clock.py [--runs 2] [--busy 4] [--nice -10]

Negative ``--nice`` needs root. The figures are bench_ardupilot.py's (its `fly`), plus the
clock and how long the vehicles held it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import tempfile
from pathlib import Path

from bench_ardupilot import SPEEDUP, fly, fmt, table
from flocking.base.errors import error_line
from provenance import ROOT, commit, load

OUT = ROOT / "docs" / "results" / "ardupilot-clock.md"
CLOCKS = ("wall", "vehicles")


#: the page's columns (bench_ardupilot.table's form)
COLUMNS = [
    ("run", "---:", lambda r: f"{r['run']}"),
    ("clock", "---", lambda r: r["clock"]),
    ("speed-up asked / held", "---:", lambda r: f"{r['speedup']:g} / {r['speedup_held']:.2f}"),
    ("held back [s]", "---:", lambda r: fmt(r["clock_held"], ".1f")),
    ("time to formation [s]", "---:", lambda r: fmt(r["time_to_formation"], ".1f")),
    ("least separation reported / true [m]", "---:",
     lambda r: f"{fmt(r['min_sep_reported'], '.2f')} / {fmt(r['min_sep_true'], '.2f')}"),
    ("final RMS true [m]", "---:", lambda r: fmt(r["rms_true"])),
    ("setpoints [Hz]", "---:", lambda r: fmt(r["setpoint_hz"], ".2f")),
    ("flight wall [s]", "---:", lambda r: f"{r['wall']:.0f}"),
]  # fmt: skip


def page(rows: list[dict], args, started: str, loads: tuple[str, str]) -> str:
    cmd = "PYTHONPATH=src python benchmarks/bench_ardupilot_clock.py " + " ".join(sys.argv[1:])
    return f"""# The station's clock when SITL falls behind

Written by `{cmd.strip()}` on {started} UTC, commit {commit()}, on this 2-core machine; load
average before / after: {loads[0]} / {loads[1]}.

Each row is the built-in `six-arducopter` mission (the paper's formation, outdoors) on six new
ArduCopter SITL instances at `--speedup {args.speedup:g}`, flown by the station with
`station.clock` as named, beside {args.busy} busy loops (`python -c 'while True: pass'`) at
`nice {args.nice}` from the takeoff to the landing: SITL then runs slower than its speed-up
("held", its clock over the wall clock). On `"wall"` the station's mission time runs at
{args.speedup:g} regardless; on `"vehicles"` it is held at most 0.5 s ahead of the slowest
vehicle's clock ("held back": mission seconds in all, preflight included). Times and rates are
mission time; "true" separations are SITL's own positions (SIM_STATE), the least over the
flight. The same mission on a quiet machine: docs/results/ardupilot.md.

{table(rows, COLUMNS)}
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=2, help="missions per clock (alternating)")
    p.add_argument("--busy", type=int, default=4, help="busy loops beside each flight")
    p.add_argument("--nice", type=int, default=-10, help="their CPU priority (negative: root)")
    p.add_argument("--speedup", type=float, default=SPEEDUP)
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args()
    if args.runs < 1 or args.busy < 0:
        print(error_line("--runs must be >= 1 and --busy >= 0"), file=sys.stderr)
        return 2
    started = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M")
    load0 = load()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            for clock in CLOCKS:
                folder = Path(tmp) / f"{clock}-{k}"
                row = fly("arducopter", args.speedup, folder, args.busy, args.nice, clock=clock)
                rows.append({"run": k + 1, **row})
                print(json.dumps(rows[-1]), flush=True)
                Path(args.out).write_text(page(rows, args, started, (load0, load())))
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
