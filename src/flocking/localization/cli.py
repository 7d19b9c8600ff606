"""``flocking localize``: Monte Carlo of the localization estimators against the bound.

Wire into the main parser with ``add_parser(subparsers)``; the subcommand's ``func`` is
:func:`run`, which returns the exit code (0 ok, 2 bad input).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from .errors import LocalizationError

__all__ = ["add_parser", "run"]

PROG = "flocking localize"
ERROR_PREFIX = "flocking: error: "  # the same prefix as every other subcommand


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``localize`` subcommand on an argparse subparsers object.

    Numbers are parsed by :func:`run` (not by argparse) so that every bad value gives one
    line on stderr and exit code 2.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The object returned by ``ArgumentParser.add_subparsers()``.

    Returns
    -------
    argparse.ArgumentParser
        The ``localize`` parser (``func=run`` is set as a default).
    """
    p = subparsers.add_parser(
        "localize",
        help="WSN range localization: Monte Carlo of estimators vs the Cramer-Rao bound",
        description=(
            "Draw random positions in a room of reference nodes, simulate time-of-flight "
            "ranges, locate each position with the chosen estimators and compare their "
            "errors with the Cramer-Rao bound. Writes summary.csv, summary.md, "
            "error_cdf.png and error_map.png to --out."
        ),
    )
    p.add_argument(
        "--layout",
        default="paper-room",
        help="built-in layout (paper-room, box, floor-2d) or a .toml file (default paper-room)",
    )
    p.add_argument(
        "--sigma",
        default=None,
        help="range noise std for every node [m] (default: the layout's per-node sigma)",
    )
    p.add_argument("--trials", default="1000", help="Monte Carlo positions (default 1000)")
    p.add_argument(
        "--methods",
        default="paper,lls,nls",
        help="comma-separated: paper, lls, nls, nls-soft_l1, nls-huber, nls-cauchy",
    )
    p.add_argument("--seed", default="0", help="seed of numpy.random.default_rng (default 0)")
    p.add_argument("--out", default="out/localize", help="output directory (default out/localize)")
    g = p.add_argument_group("ranging model")
    g.add_argument("--bias", default="0", help="constant range bias [m] (default 0)")
    g.add_argument(
        "--clock-offset-ns",
        default="0",
        help="unknown-node clock offset [ns]; 1 ns is about -0.3 m (default 0)",
    )
    g.add_argument("--nlos-prob", default="0", help="probability of an NLOS range (default 0)")
    g.add_argument("--nlos-mean", default="1.0", help="mean NLOS excess range [m] (default 1)")
    g.add_argument("--drop-prob", default="0", help="packet drop probability (default 0)")
    g = p.add_argument_group("estimators and sampling")
    g.add_argument(
        "--margin", default="0.5", help="keep positions this far from the walls [m] (default 0.5)"
    )
    g.add_argument("--phi", default=None, help="paper test (a) half-width [deg]")
    g.add_argument("--theta", default=None, help="paper test (b) 60-degree half-width [deg]")
    g.add_argument("--omega", default=None, help="paper test (b) 90-degree half-width [deg]")
    g.add_argument(
        "--f-scale", default="1.0", help="robust-loss margin in units of sigma (default 1)"
    )
    g = p.add_argument_group("map")
    g.add_argument("--no-map", action="store_true", help="skip the bound / error map")
    g.add_argument("--map-height", default=None, help="z of the map slice [m] (default mid-room)")
    g.add_argument("--map-resolution", default="0.5", help="map grid spacing [m] (default 0.5)")
    g.add_argument("--map-trials", default="5", help="range draws per map cell (default 5)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)
    return p


class _BadInput(Exception):
    pass


def _float(
    args: argparse.Namespace,
    name: str,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
) -> float:
    raw = getattr(args, name)
    flag = "--" + name.replace("_", "-")
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise _BadInput(f"{flag} must be a number, got {raw!r}") from None
    if not math.isfinite(v):
        raise _BadInput(f"{flag} must be finite, got {raw!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise _BadInput(f"{flag} must be {'>' if lo_open else '>='} {lo:g}, got {raw}")
    if hi is not None and v > hi:
        raise _BadInput(f"{flag} must be <= {hi:g}, got {raw}")
    return v


def _int(args: argparse.Namespace, name: str, *, lo: int) -> int:
    raw = getattr(args, name)
    flag = "--" + name.replace("_", "-")
    try:
        v = int(str(raw), 10)
    except ValueError:
        raise _BadInput(f"{flag} must be an integer, got {raw!r}") from None
    if v < lo:
        raise _BadInput(f"{flag} must be >= {lo}, got {raw}")
    return v


class _Progress:
    """One updating stderr line (periodic lines when stderr is not a terminal)."""

    def __init__(self, label: str, quiet: bool) -> None:
        self.label = label
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.last_pct = 0

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        pct = int(100 * done / total)
        if not self.tty and pct // 10 == self.last_pct // 10 and done != total:
            return
        self.last_pct = pct
        el = time.perf_counter() - self.t0
        msg = f"{PROG}: {self.label} {done}/{total} ({pct}%, {el:.1f} s)"
        if self.tty:
            end = "\n" if done == total else ""
            print("\r" + msg, end=end, file=sys.stderr, flush=True)
        else:
            print(msg, file=sys.stderr, flush=True)


def _build(args: argparse.Namespace):
    from .io import resolve_layout
    from .montecarlo import MonteCarloConfig
    from .paper_estimator import DEFAULT_OMEGA_DEG, DEFAULT_PHI_DEG, DEFAULT_THETA_DEG
    from .ranging import RangingModel

    layout = resolve_layout(str(args.layout))
    if args.sigma is not None:
        layout = layout.with_sigma(_float(args, "sigma", lo=0.0, lo_open=True))
    methods = tuple(m.strip() for m in str(args.methods).split(",") if m.strip())
    model = RangingModel(
        bias=_float(args, "bias"),
        clock_offset=_float(args, "clock_offset_ns") * 1e-9,
        nlos_prob=_float(args, "nlos_prob", lo=0.0, hi=1.0),
        nlos_mean=_float(args, "nlos_mean", lo=0.0),
        drop_prob=_float(args, "drop_prob", lo=0.0, hi=1.0),
    )
    if model.drop_prob >= 1.0:
        raise _BadInput("--drop-prob must be < 1, got 1 (every range would be dropped)")

    def angle(name: str, default: float) -> float:
        return default if getattr(args, name) is None else _float(args, name, lo=0.0, hi=180.0)

    config = MonteCarloConfig(
        methods=methods,
        n_trials=_int(args, "trials", lo=1),
        model=model,
        margin=_float(args, "margin", lo=0.0),
        phi_deg=angle("phi", DEFAULT_PHI_DEG),
        theta_deg=angle("theta", DEFAULT_THETA_DEG),
        omega_deg=angle("omega", DEFAULT_OMEGA_DEG),
        f_scale=_float(args, "f_scale", lo=0.0, lo_open=True),
    )
    seed = _int(args, "seed", lo=0)
    map_opts = None
    if not args.no_map:
        map_opts = {
            "height": None if args.map_height is None else _float(args, "map_height"),
            "resolution": _float(args, "map_resolution", lo=0.0, lo_open=True),
            "trials_per_cell": _int(args, "map_trials", lo=1),
        }
    return layout, config, seed, map_opts


def run(args: argparse.Namespace) -> int:
    """Run ``flocking localize`` on parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From the parser registered by :func:`add_parser`.

    Returns
    -------
    int
        0 on success, 2 on bad input (one line on stderr).
    """
    try:
        layout, config, seed, map_opts = _build(args)
        if not str(args.out).strip():
            raise _BadInput("--out: empty; give a folder")
        out = Path(str(args.out))
        if out.exists() and not out.is_dir():
            raise _BadInput(f"--out {out} exists and is not a directory")
        from flocking.base.errors import UsageError
        from flocking.base.outdir import check_out_dir

        try:
            check_out_dir(out)
        except UsageError as exc:
            raise _BadInput(str(exc)) from None
        # Check the map arguments against the room before the long run.
        if map_opts is not None:
            h = map_opts["height"]
            if (
                h is not None
                and layout.dim == 3
                and not (layout.room_min[2] <= h <= layout.room_max[2])
            ):
                raise _BadInput(
                    f"--map-height {h:g} is outside the room "
                    f"[{layout.room_min[2]:g}, {layout.room_max[2]:g}] m"
                )
        from .montecarlo import error_map, run_monte_carlo, sample_positions

        sample_positions(layout, 1, np.random.default_rng(0), config.margin)  # margin check
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _BadInput(f"cannot create --out {out}: {exc.strerror or exc}") from None
        from flocking.base.atomic import remove_stale_temporaries
        from flocking.runs.io import begin_folder

        remove_stale_temporaries(out)
        begin_folder(out)  # complete.json again only once every file is written
    except (_BadInput, LocalizationError) as exc:
        print(ERROR_PREFIX + " ".join(str(exc).split()), file=sys.stderr)
        return 2

    from .io import format_summary, write_summary_csv, write_summary_markdown
    from .plots import plot_error_cdf, plot_error_map

    rng = np.random.default_rng(seed)
    result = run_monte_carlo(layout, config, rng, progress=_Progress("trials", args.quiet))
    summary = result.summary()
    sig = layout.sigmas
    sig_txt = f"{sig[0]:g} m" if np.all(sig == sig[0]) else f"{sig.min():g}-{sig.max():g} m"
    head = (
        f"layout {layout.name} ({len(layout.nodes)} nodes, {layout.dim}D), sigma {sig_txt}, "
        f"{config.n_trials} trials, seed {seed}"
    )
    print(head)
    print(format_summary(summary), end="")
    from flocking.base.atomic import atomic_write

    def whole(path: Path, write) -> Path:
        atomic_write(path, write)
        return path

    written = [
        whole(out / "summary.csv", lambda p: write_summary_csv(summary, p)),
        whole(out / "summary.md", lambda p: write_summary_markdown(summary, p, title=head)),
        whole(out / "error_cdf.png", lambda p: plot_error_cdf(result, p)),
    ]
    if map_opts is not None:
        m = error_map(layout, config, rng, progress=_Progress("map", args.quiet), **map_opts)
        written.append(whole(out / "error_map.png", lambda p: plot_error_map(m, layout, p)))
    from flocking.runs.io import COMPLETE, write_marker

    write_marker(out, [p.name for p in written], seed=seed, trials=config.n_trials)
    for p in written:
        print(f"wrote {p}")
    print(f"wrote {out / COMPLETE}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``python -m flocking.localization.cli [options]``."""
    parser = argparse.ArgumentParser(prog="flocking")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["localize", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
