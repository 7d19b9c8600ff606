"""Benchmark of the WSN localization estimators (issue 6).

Prints, for the 23-node paper room and the 8-corner box, the RMSE of each estimator and
its ratio to the Cramer-Rao bound for several noise levels, checks the target
"nonlinear least squares within 1.05 x the bound for sigma <= 0.25 m on good geometry",
and times one call of each estimator with 23 reference nodes (target: paper < 5 ms,
judged on the median; the 95th percentile is printed too).

Run: .venv/bin/python benchmarks/bench_localization.py [--trials N] [--seed S]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np

from flocking.localization import (
    MonteCarloConfig,
    box_layout,
    lls_estimate,
    nls_estimate,
    paper_estimate,
    paper_room_layout,
    run_monte_carlo,
)

SIGMAS = (0.05, 0.1, 0.25)
METHODS = ("paper", "lls", "nls")
NLS_TARGET = 1.05
PAPER_MS_TARGET = 5.0


def accuracy_table(trials: int, seed: int) -> bool:
    print(f"Accuracy: {trials} random positions per row, 0.5 m from the walls, seed {seed}")
    head = f"{'layout':<11} {'sigma_m':>7} {'crlb_m':>7}"
    for m in METHODS:
        head += f" {m + '_rmse':>10} {m + '/crlb':>10}"
    print(head + "  fallback  nls<=1.05")
    ok = True
    for layout in (paper_room_layout(), box_layout()):
        for sigma in SIGMAS:
            lay = layout.with_sigma(sigma)
            cfg = MonteCarloConfig(methods=METHODS, n_trials=trials)
            s = {
                x.method: x
                for x in run_monte_carlo(lay, cfg, np.random.default_rng(seed)).summary()
            }
            line = f"{lay.name:<11} {sigma:>7.2f} {s['nls'].crlb_rmse:>7.4f}"
            for m in METHODS:
                line += f" {s[m].rmse:>10.4f} {s[m].ratio:>10.3f}"
            good = lay.name == "paper-room"  # the target applies to the good geometry
            passed = s["nls"].ratio <= NLS_TARGET
            ok &= passed or not good
            verdict = ("PASS" if passed else "FAIL") if good else "(info)"
            fb = f"{s['paper'].n_fallback / trials:.0%}"
            print(line + f"  {fb:>8}  {verdict}")
    return ok


def _time(fn, reps: int) -> tuple[float, float]:
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    t = np.array(t) * 1e3
    return float(np.median(t)), float(np.percentile(t, 95))


def timing_table(seed: int) -> bool:
    lay = paper_room_layout(sigma=0.1)
    a, s = lay.anchors, lay.sigmas
    rng = np.random.default_rng(seed)
    xs = rng.uniform([0.5, 0.5, 0.5], [9.5, 7.5, 2.5], (200, 3))
    rs = np.linalg.norm(a[None] - xs[:, None], axis=2) + rng.normal(0, 0.1, (200, 23))
    paper_estimate(a, rs[0])  # warm the subset-index cache
    fb = np.array([paper_estimate(a, r).fallback for r in rs])
    cases = {
        "paper (all)": lambda i: paper_estimate(a, rs[i]),
        "paper (H not empty)": lambda i: paper_estimate(
            a, rs[np.flatnonzero(~fb)[i % (~fb).sum()]]
        ),
        "paper (fallback)": lambda i: paper_estimate(
            a, rs[np.flatnonzero(fb)[i % max(fb.sum(), 1)]]
        ),
        "lls": lambda i: lls_estimate(a, rs[i]),
        "nls": lambda i: nls_estimate(a, rs[i], s),
        "nls-soft_l1": lambda i: nls_estimate(a, rs[i], s, loss="soft_l1"),
    }
    print("Time per call, 23 reference nodes (C(23,4) = 8855 subsets), 200 positions x 3")
    print(f"{'estimator':<20} {'median_ms':>9} {'p95_ms':>7}")
    ok = True
    for name, f in cases.items():
        if name == "paper (fallback)" and not fb.any():
            continue
        it = iter(range(10**9))
        med, p95 = _time(lambda f=f, it=it: f(next(it) % 200), 600)
        if name.startswith("paper"):
            ok &= med < PAPER_MS_TARGET
        print(f"{name:<20} {med:>9.3f} {p95:>7.3f}")
    print(f"paper < {PAPER_MS_TARGET:g} ms (median of every case): {'PASS' if ok else 'FAIL'}")
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()}, {platform.system()}"
    )
    ok = accuracy_table(args.trials, args.seed)
    print()
    ok &= timing_table(args.seed)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
