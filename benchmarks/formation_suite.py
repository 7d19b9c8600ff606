"""The formation tables of docs/results: every built-in formation scenario, every guidance law,
5 seeds, WSN positions off and on, judged by the vehicles' bodies.

Run from the repository root::

    python benchmarks/formation_suite.py [OUT] [--only wsn-off|wsn-on]   # OUT: out/formation-suite

It runs ``flocking compare formation-same-height formation-obstacle formation-layers
--algorithms fmoa,olfati-saber,direct,capt --seeds 5`` twice (into ``OUT/wsn-off`` and, with
``--set localization.enabled=true``, ``OUT/wsn-on``; both resumable) and writes
``docs/results/formation-suite.md`` and ``docs/results/formation-suite-wsn.md``: the command,
date and commit, the comparison's summary (success = formed, no collision, no body inside an
obstacle) and a table of the obstacle and assignment measures per scenario and law: the least
body clearance over the seeds, the seeds whose bodies (and whose centres) entered an obstacle,
the body-inside frames, and the assignment's loss (on the truth; on the estimates with WSN on).
``--only`` runs (or resumes) one half and writes its page. The WSN-on page ends with the two
halves side by side, seed for seed, when ``OUT/wsn-off`` holds the same flights.
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from flocking.experiments.stats import format_number, mean_ci
from provenance import commit
from provenance import load as load_avg

SCENARIOS = ("formation-same-height", "formation-obstacle", "formation-layers")
LAWS = "fmoa,olfati-saber,direct,capt"
SEEDS = 5
RESULTS = Path("docs/results")


def compare_args(out: Path, wsn: bool) -> list[str]:
    extra = ["--set", "localization.enabled=true"] if wsn else []
    return ["compare", *SCENARIOS, "--algorithms", LAWS, "--seeds", str(SEEDS), *extra,
            "--workers", "2", "--quiet", "--out", str(out)]  # fmt: skip


def load(folder: Path) -> list[dict]:
    rows: dict[str, dict] = {}
    with open(folder / "runs.jsonl") as fh:
        for line in fh:
            if line.strip():
                r = json.loads(line)
                rows[r["id"]] = r  # the last write per id wins
    return [r for r in rows.values() if r.get("status", "ok") == "ok"]


def ci(values: list[float]) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "—"
    m, lo, hi = mean_ci(values)
    return format_number(m) if lo != lo else f"{format_number(m)} [{format_number(lo)}, " \
        f"{format_number(hi)}]"  # fmt: skip


def body_table(rows: list[dict], wsn: bool) -> str:
    by: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in rows:
        by[(r["scenario"], r["algorithm"])].append(r)
    head = ["scenario", "algorithm", "n", "least body clearance [m]",
            "least centre clearance [m]", "seeds with a body inside", "seeds with a centre inside",
            "body-inside frames (mean, 95% CI)", "collision frames", "assignment loss"]  # fmt: skip
    if wsn:
        head.append("assignment loss on the estimates")
    lines = ["| " + " | ".join(head) + " |", "| --- | --- |" + " ---: |" * (len(head) - 2)]
    order = {s: k for k, s in enumerate(SCENARIOS)}
    laws = LAWS.split(",")
    for (scen, law), group in sorted(
        by.items(), key=lambda x: (order[x[0][0]], laws.index(x[0][1]))
    ):
        clear = [r["min_clearance"] for r in group if r["min_clearance"] is not None]
        centre = [r["min_centre_clearance"] for r in group if r["min_centre_clearance"] is not None]
        cells = [
            scen, law, str(len(group)),
            format_number(min(clear)) if clear else "— (no obstacle)",
            format_number(min(centre)) if centre else "— (no obstacle)",
            f"{sum(r['inside_steps'] > 0 for r in group)} of {len(group)}",
            f"{sum(r['centre_inside_steps'] > 0 for r in group)} of {len(group)}",
            ci([r["inside_steps"] for r in group]),
            str(sum(r["collision_steps"] for r in group)),
            f"{ci([r['assignment_loss'] for r in group])} (least "
            f"{format_number(min(r['assignment_loss'] for r in group))})",
        ]  # fmt: skip
        if wsn:
            est = [r["assignment_loss_estimated"] for r in group]
            cells.append(f"{ci(est)} (least {format_number(min(est))})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def mean(values: list) -> str:
    values = [v for v in values if v is not None]
    return format_number(sum(values) / len(values)) if values else "—"


def least(values: list) -> str:
    values = [v for v in values if v is not None]
    return format_number(min(values)) if values else "—"


def versus_table(off: list[dict], on: list[dict]) -> str:
    """WSN off against on, per scenario and law, over the seeds both halves flew (same seed,
    same starts): successes, mean final RMS, mean time to formation (over the seeds that formed),
    the least body clearance, the seeds with a body inside, the mean assignment loss on the
    truth, and the estimator's mean RMSE."""
    key = lambda r: (r["scenario"], r["algorithm"], r["seed"])  # noqa: E731
    off_by = {key(r): r for r in off}
    by: dict[tuple[str, str], list[tuple[dict, dict]]] = defaultdict(list)
    for r in on:
        if key(r) in off_by:
            by[(r["scenario"], r["algorithm"])].append((off_by[key(r)], r))
    head = ["scenario", "algorithm", "seeds", "successes", "final RMS [m]",
            "time to formation [s]", "least body clearance [m]", "seeds with a body inside",
            "assignment loss", "WSN RMSE [m]"]  # fmt: skip
    lines = [
        "| " + " | ".join(head) + " |",
        "| --- | --- |" + " ---: |" * (len(head) - 2),
    ]
    order = {s: k for k, s in enumerate(SCENARIOS)}
    laws = LAWS.split(",")

    def pair(f, group: list[tuple[dict, dict]], name: str) -> str:
        return f"{f([a[name] for a, _ in group])} / {f([b[name] for _, b in group])}"

    def seeds(values: list) -> str:
        return str(sum(bool(v) for v in values))

    def entered(values: list) -> str:
        return str(sum(v > 0 for v in values))

    for (scen, law), group in sorted(
        by.items(), key=lambda x: (order[x[0][0]], laws.index(x[0][1]))
    ):
        cells = [
            scen, law, str(len(group)),
            pair(seeds, group, "success"),
            pair(mean, group, "formation_rms_final"),
            pair(mean, group, "time_to_formation"),
            pair(least, group, "min_clearance"),
            pair(entered, group, "inside_steps"),
            pair(mean, group, "assignment_loss"),
            mean([b.get("localization_rmse") for _, b in group]),
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def count_done(folder: Path) -> int:
    return len(load(folder)) if (folder / "runs.jsonl").exists() else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default="out/formation-suite", type=Path)
    ap.add_argument("--only", choices=("wsn-off", "wsn-on"), help="run and write one half")
    opts = ap.parse_args()
    out = opts.out
    for wsn, name in ((False, "formation-suite.md"), (True, "formation-suite-wsn.md")):
        folder = out / ("wsn-on" if wsn else "wsn-off")
        if opts.only and opts.only != folder.name:
            continue
        args = compare_args(folder, wsn)
        before = count_done(folder)
        started = datetime.datetime.now()
        subprocess.run([sys.executable, "-m", "flocking.cli", *args], check=True)
        wall = (datetime.datetime.now() - started).total_seconds()
        rows = load(folder)
        resumed = (
            f" (resumed: {before} of them were already in `{folder}`, so the wall time is "
            "the rest's)"
            if before
            else ""
        )
        summary = (folder / "summary.md").read_text().split("\n", 2)[2].strip()
        text = (
            f"# Formation suite, WSN positions {'on (NLS, sigma = 0.1 m, 10 Hz)' if wsn else 'off'}"
            f"\n\nWritten by `python benchmarks/formation_suite.py` on "
            f"{started:%Y-%m-%d %H:%M}, commit {commit()}, {len(rows)} flights, {wall:.0f} s "
            f"wall (2 workers; load {load_avg()} when it ended){resumed}.\n"
            f"Command: `flocking {' '.join(args[:-2])}`.\n\n"
            "Every clearance, collision and inside count is the vehicles' bodies': a ball of the "
            "preset's `body_radius` (Iris: 0.384 m, the arm span plus a propeller) about each "
            "centre, in 3D. Success = formed (RMS below 0.1 m for good), no collision (centres "
            "closer than the body diameter), no body inside an obstacle.\n\n"
            f"{summary}\n\nObstacles, collisions and the assignment, over the seeds "
            "(assignment loss: the chosen assignment's total distance from the true starts "
            "over the least any assignment could fly from them"
            + ("; on the estimates: the same on the positions the mission saw" if wsn else "")
            + "):\n\n"
            + body_table(rows, wsn)
            + "\n"
        )
        off = out / "wsn-off"
        if wsn and count_done(off):
            text += (
                "\n## Against WSN off\n\nEach cell is WSN off / WSN on, over the seeds both "
                f"halves flew (the same starts), from `{off}/runs.jsonl` and "
                f"`{folder}/runs.jsonl` (the off half: [its page](formation-suite.md)); final "
                "RMS, assignment loss (on the truth) and RMSE (the WSN estimator's, WSN on only) "
                "are means over the seeds, the time to formation over the seeds that formed:\n\n"
                + versus_table(load(off), rows)
                + "\n"
            )
        (RESULTS / name).write_text(text)
        print(f"wrote {RESULTS / name}", file=sys.stderr)


if __name__ == "__main__":
    main()
