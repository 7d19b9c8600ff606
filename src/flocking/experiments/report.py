"""What a comparison or sweep writes besides ``runs.jsonl``: tables, figures, the marker.

``runs.csv`` (every row), ``summary.md`` (the tables), ``figure7.png`` (path lengths, when there
is no grid), ``figure6-STEM.png`` (FMOA's seed-0 run of each scenario of this comparison), then
``complete.json`` last (see :mod:`flocking.runs.io`). Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path
from typing import Any

from flocking.base.atomic import write_text
from flocking.experiments.compare import Comparison, comparison_markdown

RUNS_CSV = "runs.csv"
SUMMARY_MD = "summary.md"
FIGURE7 = "figure7.png"
RUNS_JSONL = "runs.jsonl"


def write_rows_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    """Every row as CSV (the union of the keys as columns, ``overrides`` left out)."""
    keys = list(dict.fromkeys(k for r in rows for k in r if k not in ("overrides",)))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k) for k in keys})
    return write_text(path, buf.getvalue())


def write_summary(cmp: Comparison, path: Path, title: str) -> str:
    """``summary.md``: a title, the date and the tables; returns the tables' Markdown."""
    md = comparison_markdown(cmp)
    stamp = time.strftime("%Y-%m-%d")
    write_text(path, f"# {title}\n\nMeasured {stamp}.\n\n{md}\n")
    return md


def figure6_runs(cmp: Comparison) -> list[tuple[str, Path, str]]:
    """``(stem, run folder, task id)`` of the FMOA seed-0 runs kept by this comparison."""
    out = []
    for task in cmp.tasks:
        save = task.payload.get("save_dir")
        if save and task.payload["scenario"]["algorithm"] == "fmoa":
            folder = Path(save)
            out.append((folder.name[: -len("-fmoa")], folder, task.id))
    return out


def write_figures(cmp: Comparison, out: Path) -> list[str]:
    """Figure 7 and the Figure 6 panels of this comparison; returns the names written.

    A run folder is drawn only when its marker says it holds this comparison's run, and Figure 6
    panels of an earlier comparison in the same ``out`` are removed, so a reused ``--out`` never
    shows panels of another comparison.
    """
    from flocking.runs.io import load_run, read_marker
    from flocking.runs.plots import panels_figure, path_length_figure, save_figure
    from flocking.scenarios import build_world
    from flocking.scenarios.validate import scenario_param

    written = []
    ok = [r for r in cmp.rows if r.get("status") == "ok"]
    if not cmp.group_keys and ok:
        fig = path_length_figure(cmp.summary, cmp.algorithms, cmp.ratios)
        save_figure(fig, out / FIGURE7)
        written.append(FIGURE7)
    for stem, folder, tid in figure6_runs(cmp):
        marker = read_marker(folder)
        if marker is None or marker.get("id") != tid:
            continue
        scen, traj, _ = load_run(folder)
        fig = panels_figure(
            traj,
            build_world(scen).obstacles,
            scenario_param(scen, "d"),
            scen.stop.delta_d,
            6,
            f"{scen.name}, FMOA, seed {scen.seed}",
        )
        name = f"figure6-{stem}.png"
        save_figure(fig, out / name)
        written.append(name)
    for old in out.glob("figure6-*.png"):  # panels of an earlier comparison in this --out
        if old.name not in written:
            old.unlink()
    return written


def write_report(cmp: Comparison, out: Path, title: str) -> tuple[str, list[str]]:
    """Tables, figures and the marker of a finished comparison.

    Returns
    -------
    markdown : str
        The summary tables (what ``summary.md`` holds under its title).
    written : list of str
        The file names written into ``out``, ``runs.jsonl`` first.
    """
    from flocking.runs.io import run_metadata, write_marker

    out = Path(out)
    write_rows_csv(cmp.rows, out / RUNS_CSV)
    md = write_summary(cmp, out / SUMMARY_MD, title)
    written = [RUNS_JSONL, RUNS_CSV, SUMMARY_MD, *write_figures(cmp, out)]
    write_marker(
        out,
        written,
        runs=len(cmp.rows),
        failed=len(cmp.failed),
        **{"backend": run_metadata()["backend"]},
    )
    return md, written
