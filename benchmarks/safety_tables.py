"""Tables of the safety re-measurement from ``runs.jsonl`` files of ``flocking compare``.

``python benchmarks/safety_tables.py suite OUT/runs.jsonl`` prints, per scenario and law, the
runs, the success rate by :func:`flocking.model.metrics.success_flags` (zero collisions required),
the
settled count, the flocking path length and settle time (mean and 95% CI over settled runs),
the collision steps, the smallest distance, the agent-steps inside obstacles and the peak speed
and acceleration.

``python benchmarks/safety_tables.py dt A/runs.jsonl B/runs.jsonl`` compares two step sizes on
the same seeds: for each scenario, law and metric, both means with their CIs, the difference,
and whether it is smaller than the larger CI half-width.
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict

from flocking.experiments.stats import format_number, mean_ci, success_rate
from flocking.model.metrics import success_flags


def load(path: str) -> list[dict]:
    """The rows of a ``runs.jsonl``, one per run id (the last write wins, as in the store)."""
    rows: dict[str, dict] = {}
    with open(path) as fh:
        for line in fh:
            if line.strip():
                r = json.loads(line)
                rows[r["id"]] = r
    return list(rows.values())


def groups(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    out: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        if "error" in r and r.get("settled") is None:
            continue
        out[(r["scenario"], r["algorithm"])].append(r)
    return dict(out)


def ci(values) -> str:
    m, lo, hi = mean_ci([v for v in values if v is not None and not math.isnan(v)])
    if math.isnan(m):
        return "—"
    if math.isnan(lo):
        return format_number(m)
    return f"{format_number(m)} [{format_number(lo)}, {format_number(hi)}]"


def suite_table(rows: list[dict]) -> str:
    lines = [
        "| scenario | algorithm | runs | success rate | settled | flocking path length [m] | "
        "t settled [s] | collision steps | min distance [m] | agent-steps inside | "
        "min clearance [m] | peak speed [m/s] | peak accel [m/s^2] | frozen agent-steps |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
        "| ---: |",
    ]
    for (scen, alg), rs in groups(rows).items():
        rs = sorted(rs, key=lambda r: r["seed"])
        flags = [success_flags(r)["success"] for r in rs]
        rate, lo, hi = success_rate(flags)
        settled = [r for r in rs if r["settled"]]
        lines.append(
            f"| {scen} | {alg} | {len(rs)} | {format_number(rate)} [{format_number(lo)}, "
            f"{format_number(hi)}] | {len(settled)}/{len(rs)} | "
            f"{ci(r['flocking_path_length'] for r in settled)} | "
            f"{ci(r['t_settled'] for r in settled)} | "
            f"{sum(r['collision_steps'] for r in rs)} | "
            f"{format_number(min(r['min_distance'] for r in rs))} | "
            f"{sum(r['agent_steps_inside'] for r in rs)} | "
            f"{format_number(min(r['min_clearance'] for r in rs))} | "
            f"{format_number(max(r['peak_speed'] for r in rs))} | "
            f"{format_number(max(r['peak_accel'] for r in rs))} | "
            f"{sum(r.get('safety_frozen', 0) for r in rs)} |"
        )
    return "\n".join(lines) + "\n"


DT_METRICS = ("t_settled", "flocking_path_length", "t_formed", "min_distance", "peak_speed")


def dt_table(rows_a: list[dict], rows_b: list[dict]) -> str:
    """Same seeds at two step sizes: means, CIs and whether they differ by less than the CI."""
    ga, gb = groups(rows_a), groups(rows_b)
    lines = [
        "| scenario | algorithm | metric | runs | dt = 0.01 s | dt = 0.005 s | difference | "
        "within CI half-width |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for key in sorted(set(ga) & set(gb)):
        seeds = sorted({r["seed"] for r in ga[key]} & {r["seed"] for r in gb[key]})
        a = {r["seed"]: r for r in ga[key]}
        b = {r["seed"]: r for r in gb[key]}
        settled = [f"{sum(a[s]['settled'] for s in seeds)}/{len(seeds)}",
                   f"{sum(b[s]['settled'] for s in seeds)}/{len(seeds)}"]  # fmt: skip
        lines.append(f"| {key[0]} | {key[1]} | settled | {len(seeds)} | {settled[0]} | "
                     f"{settled[1]} | | |")  # fmt: skip
        for m in DT_METRICS:
            va = [a[s][m] for s in seeds if a[s][m] is not None and not math.isnan(a[s][m])]
            vb = [b[s][m] for s in seeds if b[s][m] is not None and not math.isnan(b[s][m])]
            ma, la, ha = mean_ci(va)
            mb, lb, hb = mean_ci(vb)
            if math.isnan(ma) or math.isnan(mb):
                continue
            half = max((ha - la) / 2 if not math.isnan(la) else 0.0,
                       (hb - lb) / 2 if not math.isnan(lb) else 0.0)  # fmt: skip
            diff = mb - ma
            lines.append(
                f"| {key[0]} | {key[1]} | {m} | {len(va)}/{len(vb)} | {ci(va)} | {ci(vb)} | "
                f"{format_number(diff)} | {'yes' if abs(diff) < half else 'NO'} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    kind, *paths = argv
    if kind == "suite":
        rows = [r for p in paths for r in load(p)]
        print(suite_table(rows), end="")
    elif kind == "dt":
        print(dt_table(load(paths[0]), load(paths[1])), end="")
    else:
        raise SystemExit("usage: safety_tables.py suite RUNS.jsonl... | dt A.jsonl B.jsonl")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
