"""Files: reading layout TOML files, writing result tables (CSV, Markdown)."""

from __future__ import annotations

import csv
import tomllib
from collections.abc import Sequence
from pathlib import Path

from .layouts import BUILTIN_LAYOUTS, Layout, LayoutError, builtin_layout, layout_from_dict
from .montecarlo import MethodSummary

__all__ = [
    "SUMMARY_COLUMNS",
    "format_summary",
    "read_layout",
    "resolve_layout",
    "write_summary_csv",
    "write_summary_markdown",
]

#: Columns of the summary table: (header, attribute, format).
SUMMARY_COLUMNS = (
    ("method", "method", "{}"),
    ("trials", "n_trials", "{}"),
    ("failed", "n_failed", "{}"),
    ("fallback", "n_fallback", "{}"),
    ("rmse_m", "rmse", "{:.4f}"),
    ("median_m", "median", "{:.4f}"),
    ("p95_m", "p95", "{:.4f}"),
    ("crlb_m", "crlb_rmse", "{:.4f}"),
    ("ratio", "ratio", "{:.3f}"),
)


MAX_LAYOUT_BYTES = 4 * 2**20  # [bytes] a layout file is a few kB


def read_layout(path: str | Path) -> Layout:
    """Read a layout TOML file (format: :mod:`flocking.localization.layouts`).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Layout

    Raises
    ------
    LayoutError
        Missing file, TOML syntax error or invalid content; one line naming the file.
    """
    from flocking.base.errors import UsageError
    from flocking.base.files import read_small_text

    p = Path(path)
    if not p.exists() and not p.is_symlink():
        raise LayoutError(f"{p}: no such layout file")
    try:  # never blocks on a FIFO or reads a device; a layout is a few kB
        text = read_small_text(p, MAX_LAYOUT_BYTES)
    except UsageError as exc:
        raise LayoutError(f"{p}: layout file: {exc.problem}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LayoutError(f"{p}: invalid TOML: {exc}") from None
    return layout_from_dict(data, source=str(p), name=p.stem)


def resolve_layout(name_or_path: str) -> Layout:
    """A built-in layout by name, or a layout file by path (``*.toml`` or an existing file).

    Raises
    ------
    LayoutError
    """
    if name_or_path in BUILTIN_LAYOUTS:
        return builtin_layout(name_or_path)
    if name_or_path.endswith(".toml") or Path(name_or_path).is_file():
        return read_layout(name_or_path)
    return builtin_layout(name_or_path)  # raises with the list of built-in names


def _cells(s: MethodSummary) -> list[str]:
    return [fmt.format(getattr(s, attr)) for _, attr, fmt in SUMMARY_COLUMNS]


def format_summary(summaries: Sequence[MethodSummary], *, markdown: bool = False) -> str:
    """Render summaries as an aligned text table or a Markdown table.

    Returns
    -------
    str
        Ends with a newline.
    """
    head = [h for h, _, _ in SUMMARY_COLUMNS]
    rows = [_cells(s) for s in summaries]
    if markdown:
        lines = ["| " + " | ".join(head) + " |"]
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in rows]
    else:
        w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
        fmt = [f"{{:<{w[0]}}}"] + [f"{{:>{x}}}" for x in w[1:]]
        lines = ["  ".join(f.format(c) for f, c in zip(fmt, head, strict=True))]
        lines += ["  ".join(f.format(c) for f, c in zip(fmt, r, strict=True)) for r in rows]
    return "\n".join(lines) + "\n"


def write_summary_csv(summaries: Sequence[MethodSummary], path: str | Path) -> Path:
    """Write the summary table as CSV (full float precision). Returns the path."""
    p = Path(path)
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([h for h, _, _ in SUMMARY_COLUMNS])
        for s in summaries:
            w.writerow([getattr(s, attr) for _, attr, _ in SUMMARY_COLUMNS])
    return p


def write_summary_markdown(
    summaries: Sequence[MethodSummary], path: str | Path, *, title: str = ""
) -> Path:
    """Write the summary table as Markdown (optionally under a ``title`` line). Returns the path."""
    p = Path(path)
    text = format_summary(summaries, markdown=True)
    if title:
        text = f"{title}\n\n{text}"
    p.write_text(text, encoding="utf-8")
    return p
