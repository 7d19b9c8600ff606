"""Where guided runs lose time, seed by seed: the figures docs/guide/guidance.md quotes.

    python benchmarks/guidance_diagnose.py squeeze --law olfati-saber --seed 0
    python benchmarks/guidance_diagnose.py stuck --layout dense-field --law olfati-saber --seed 1

``squeeze`` runs ``squeeze`` with and without per-agent guidance and prints, for each, how many
agents crossed x = 150 m through the gap between the two circles (55 < y < 75 m) and how many
round them, when the flock formed and settled, and the three agents that passed x = 180 m last
(their start and how long each was slower than 1 m/s).

``stuck`` runs a guided layout and prints the agents outside the largest connected component at
the end: where they are, how fast they go, how far each is from the nearest obstacle's surface,
and since when it has stood within 0.1 m of where it ended. ``--clearance`` plans round
obstacles grown by that much instead of the law's ``r_prime`` (to compare with ``d_prime``).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import cdist

from provenance import commit


def run(layout: str, law: str, seed: int, guided: bool, clearance: float | None = None):
    """One run of ``layout``; its result."""
    import flocking.navigation.wiring as wiring
    from flocking.runs.runner import run_scenario
    from flocking.scenarios import load_scenario

    if clearance is not None:
        wiring.clearance_of = lambda scenario: clearance
    over = ['guidance.global="per-agent"'] if guided else []
    return run_scenario(load_scenario(layout, over, algorithm=law, seed=seed), source=layout)


def squeeze(law: str, seed: int) -> None:
    for guided in (False, True):
        res = run("squeeze", law, seed, guided)
        tr, m = res.trajectory, res.metrics
        x, y = tr.q[:, :, 0], tr.q[:, :, 1]
        agents = np.arange(x.shape[1])
        at = np.argmax(x >= 150.0, axis=0)
        through = (y[at, agents] > 55.0) & (y[at, agents] < 75.0)
        print(f"{'per-agent' if guided else 'off'}: {int(through.sum())} through the gap, "
              f"{int((~through).sum())} round the circles; formed {m['t_formed']} s, settled "
              f"{m['t_settled']} s, flocking path {m['flocking_path_length']:.0f} m")  # fmt: skip
        past = np.argmax(x >= 180.0, axis=0)
        for i in np.argsort(tr.t[past])[-3:]:
            speed = np.linalg.norm(tr.p[: past[i], i], axis=1)
            slow = float(np.count_nonzero(speed < 1.0)) * (tr.t[1] - tr.t[0])
            print(f"  agent {i}: start {tr.q[0, i].round(0).tolist()}, past x = 180 m at "
                  f"{tr.t[past[i]]:.2f} s, slower than 1 m/s for {slow:.1f} s")  # fmt: skip


def stuck(layout: str, law: str, seed: int, clearance: float | None) -> None:
    res = run(layout, law, seed, True, clearance)
    tr, ob = res.trajectory, res.world.obstacles
    q = tr.q[-1]
    r = float(res.scenario.params["r"])
    _, label = connected_components(cdist(q, q) < r, directed=False)
    out = np.flatnonzero(label != np.bincount(label).argmax())
    print(f"settled {res.metrics['settled']}; {len(out)} agents outside the largest component")
    for i in out:
        surface = float((np.linalg.norm(ob.centers - q[i], axis=1) - ob.radii).min())
        moved = np.linalg.norm(tr.q[:, i] - q[i], axis=1) > 0.1
        since = tr.t[np.flatnonzero(moved)[-1] + 1] if moved.any() else tr.t[0]
        print(f"  agent {i}: at {q[i].round(2).tolist()}, speed "
              f"{np.linalg.norm(tr.p[-1, i]):.3f} m/s, {surface:.2f} m from the nearest surface, "
              f"within 0.1 m of there since {since:.1f} s")  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["squeeze", "stuck"])
    ap.add_argument("--layout", default="dense-field")
    ap.add_argument("--law", default="olfati-saber")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--clearance", type=float, default=None)
    args = ap.parse_args()
    print(f"commit {commit()}")
    if args.what == "squeeze":
        squeeze(args.law, args.seed)
    else:
        stuck(args.layout, args.law, args.seed, args.clearance)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
