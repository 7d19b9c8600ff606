"""The README table of the parameter grids, from the ``runs.jsonl`` of ``flocking sweep``.

Run from the repository root after the four sweeps (``examples/grid-*.toml``)::

    python benchmarks/grid_table.py out/grid-r_safe out/grid-d out/grid-r out/grid-n

One row per grid key, layout, value and safety setting: FMOA's and Olfati-Saber's mean flocking
path length over their settled runs, the paired ratio FMOA / Olfati-Saber (geometric mean, 95%
CI, seeds where both settled), the mean settle times, and the successes
(:func:`flocking.model.metrics.success_flags`: settled, never inside, no collision, one component).
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path

from flocking.experiments.stats import format_number, paired_ratio_ci
from flocking.model.metrics import success_flags

GRID_KEYS = ("params.r_safe", "params.d", "params.r", "agents.count")
LAWS = ("fmoa", "olfati-saber")


def load(folder: Path) -> list[dict]:
    rows: dict[str, dict] = {}
    with open(folder / "runs.jsonl") as fh:
        for line in fh:
            r = json.loads(line)
            if r.get("status") == "ok":
                rows[r["id"]] = r  # the last write per id wins
    return list(rows.values())


def mean(values: list[float]) -> str:
    return format_number(sum(values) / len(values)) if values else "—"


def table(folders: list[Path]) -> str:
    lines = [
        "| grid | layout | value | safety | FMOA path [m] | Olfati-Saber path [m] | "
        "paired ratio FMOA / OS | t settled FMOA / OS [s] | success FMOA / OS |",
        "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for folder in folders:
        rows = load(folder)
        key = next(k for k in GRID_KEYS if k in rows[0])
        cells: dict[tuple, dict[str, dict[int, dict]]] = defaultdict(lambda: defaultdict(dict))
        for r in rows:
            cells[(r["scenario"], r[key], r["simulation.safety"])][r["algorithm"]][r["seed"]] = r
        order = sorted(cells, key=lambda c: (c[0] != "paper", c[1], c[2] != "on"))
        for scen, value, safety in order:
            by = cells[(scen, value, safety)]
            settled = {a: [r for r in by[a].values() if r["settled"]] for a in LAWS}
            seeds = sorted(set(by["fmoa"]) & set(by["olfati-saber"]))
            pa = [by["fmoa"][s]["flocking_path_length"] or math.nan for s in seeds]
            pb = [by["olfati-saber"][s]["flocking_path_length"] or math.nan for s in seeds]
            ratio, lo, hi = paired_ratio_ci(pa, pb)
            ratio_cell = (
                "—" if math.isnan(ratio) else
                f"{format_number(ratio)} [{format_number(lo)}, {format_number(hi)}]"
            )  # fmt: skip
            path = [mean([r["flocking_path_length"] for r in settled[a]]) for a in LAWS]
            ts = [mean([r["t_settled"] for r in settled[a]]) for a in LAWS]
            counts = " / ".join(
                str(sum(success_flags(r)["success"] for r in by[a].values())) for a in LAWS
            )
            lines.append(
                f"| `{key}` | {scen} | {format_number(value)} | {safety} | {path[0]} | "
                f"{path[1]} | {ratio_cell} | {ts[0]} / {ts[1]} | {counts} of {len(seeds)} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(table([Path(p) for p in sys.argv[1:]]), end="")
