"""``flocking demo`` (what ``make demo`` runs): the paper scenario once, then a comparison of
both laws on the demo suite, written under one folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def demo_command(out: str | Path = "out", seeds: int = 3, quiet: bool = False) -> int:
    """``flocking demo``: the paper scenario once, then a comparison on the demo suite.

    Parameters
    ----------
    out : path
        The folder that receives ``paper-fmoa/`` and ``compare/``.
    seeds : int
        Seeds ``0 .. seeds-1`` of the comparison.
    quiet : bool
        No progress bars.

    Returns
    -------
    int
        The exit code.
    """
    from flocking.base.outdir import check_out_dir
    from flocking.experiments.cli import compare_command, seeds_from_count
    from flocking.experiments.suite import DEMO
    from flocking.runs.cli import prepare_run, run_command

    seeds_from_count(seeds)
    folder = check_out_dir(out)
    check_out_dir(folder / "paper-fmoa")
    check_out_dir(folder / "compare")
    prepare_run("paper", algorithm="fmoa")
    code = run_command("paper", folder / "paper-fmoa", algorithm="fmoa", quiet=quiet)
    if code:
        return code
    return compare_command(list(DEMO), "fmoa,olfati-saber", seeds, folder / "compare", quiet=quiet)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``demo``."""
    p = sub.add_parser("demo", help="what `make demo` runs: the paper scenario and a comparison")
    p.add_argument("--out", default="out")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=lambda a: demo_command(a.out, a.seeds, a.quiet), plots=True)


__all__ = ["add_parser", "demo_command"]
