"""The README summary of the safety re-measurement: the suite with the safety layer on and off,
beside the success counts of the README table of 2026-12-12.

Run from the repository root: ``python benchmarks/readme_safety_table.py ON.jsonl OFF.jsonl``.
"""

from __future__ import annotations

import sys

from flocking.model.metrics import success_flags
from safety_tables import load  # benchmarks/, run as a script

ORDER = (
    "paper", "head-on", "behind", "staggered", "door", "corridor", "sparse-field", "dense-field",
    "u-trap", "split-rejoin", "squeeze",
)  # fmt: skip
# README of 2026-12-12, 10 seeds, success = never inside, settled, one component
BEFORE = {
    "fmoa": dict(zip(ORDER, (10, 10, 10, 10, 7, 10, 6, 0, 0, 10, 10), strict=True)),
    "olfati-saber": dict(zip(ORDER, (10, 10, 10, 10, 0, 10, 10, 0, 0, 10, 10), strict=True)),
}


def grouped(path: str) -> dict[tuple[str, str], list[dict]]:
    """Rows per (scenario, algorithm), one per run id (:func:`safety_tables.load`)."""
    out: dict[tuple[str, str], list[dict]] = {}
    for r in load(path):
        out.setdefault((r["scenario"], r["algorithm"]), []).append(r)
    return out


def agg(rows: list[dict], key: str, fn, fmt: str) -> str:
    return format(fn(r[key] for r in rows), fmt) if rows else "—"


def successes(rows: list[dict]) -> str:
    return f"{sum(success_flags(r)['success'] for r in rows)}/{len(rows)}" if rows else "—"


def main(on_path: str, off_path: str) -> None:
    on, off = grouped(on_path), grouped(off_path)
    print(
        "| layout | law | success, safety on | success, safety off | success 2026-12-12 | "
        "collision steps on / off | min distance on / off [m] | agent-steps inside on / off | "
        "peak speed on / off [m/s] |"
    )
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for scen in ORDER:
        for alg in ("fmoa", "olfati-saber"):
            a, b = on.get((scen, alg), []), off.get((scen, alg), [])
            cells = [
                successes(a),
                successes(b),
                f"{BEFORE[alg][scen]}/10",
                f"{agg(a, 'collision_steps', sum, 'd')} / {agg(b, 'collision_steps', sum, 'd')}",
                f"{agg(a, 'min_distance', min, '.3f')} / {agg(b, 'min_distance', min, '.3f')}",
                f"{agg(a, 'agent_steps_inside', sum, 'd')} / "
                f"{agg(b, 'agent_steps_inside', sum, 'd')}",
                f"{agg(a, 'peak_speed', max, '.1f')} / {agg(b, 'peak_speed', max, '.1f')}",
            ]
            print(f"| {scen} | {alg} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
