"""Link loss, measured: a vehicle's radio dies mid-transit and the others re-form.

1. Simulated formation (`flocking formation`): formation-same-height, vehicle 2 lost 3 s
   after the assignment, seeds 0-4, ``on_loss`` reassign, hold, and hold with a 3 m cap on the
   lost sphere: time to re-formation (from the re-assignment until the RMS of the remaining
   five stays below 0.1 m) and final RMS, or how far the holding vehicles moved; the others'
   least body clearance from the lost vehicle's sphere (``lost_sphere_min_clearance``: their
   bodies, ``body_radius`` about each centre) and the guidance steps with a body inside it;
   collision frames. Then a grid: three scenarios, FMOA (and CAPT on the same-height one),
   seeds 0-2, vehicle ``seed`` lost at 2 s or 5 s, 20 s flights.
2. The ground station over MAVLink, on the wall clock: six simulated ArduCopters (point-mass
   plant, shared port, time x5, max_speed 0.5 m/s), ``on_loss = "reassign"``, vehicle 3's
   radio stopped once the transit began; the paper formation with L = 2 m (slots 2.31 m apart)
   and 3.5 m, ``--station-runs`` flights each.

Writes ``docs/results/link-loss.md`` (command, date, commit, load, the tables) and the figure
``docs/figures/link-loss.png`` (the remaining vehicles' RMS and their least body clearance from
the lost sphere over the time since the loss). Run from the repository root::

    PYTHONPATH=src python benchmarks/bench_link_loss.py [--station-runs 2] [--no-station]
"""

from __future__ import annotations

import argparse
import datetime
import multiprocessing
import socket
import sys
import tempfile
import time
import traceback
from pathlib import Path
from queue import Empty

import matplotlib
import numpy as np

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from bench_station import ORIGIN, fly_and_cut_a_radio, make_clock  # noqa: E402 (benchmarks/, run as a script)
from flocking.formation.builtin_scenarios import load_formation  # noqa: E402
from flocking.formation.metrics import formation_rms_series, lost_sphere_clearance  # noqa: E402
from flocking.formation.run import run_formation  # noqa: E402
from flocking.gcs.mission_file import StationConfig, mission_from_dict  # noqa: E402
from provenance import commit, load  # noqa: E402

SCALE = 5.0
TIMEOUT = 150.0  # [s] wall, one station flight (40 s of mission at x5, preflight, landing)
GUIDE = "../guide/formation.md#a-vehicle-lost-on-the-way-faults-on-loss"
LOST, AT = 2, 3.0
POLICIES = {
    "reassign": ["faults.on_loss=reassign"],
    "hold": ["faults.on_loss=hold"],
    "hold, cap 3 m": ["faults.on_loss=hold", "guidance.lost_travel_cap=3"],
}


def _num(x, digits=2, scale=1.0) -> str:
    return "never" if x is None else f"{scale * x:.{digits}f}"


def _table(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "| --- |" + " ---: |" * (len(head) - 1)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _series(result) -> dict:
    """The remaining vehicles' RMS (T,) and their least body clearance from a lost sphere (K,),
    over the time since the (first) loss."""
    log, tr = result.log, result.trajectory
    lost_at = log.lost_at[0]
    rms = formation_rms_series(tr.q, tr.channels["goal_q"])
    c = lost_sphere_clearance(tr.t, tr.q, log.t, log.q, log.lost_radius) - log.body_radius
    least = np.full(len(log.t), np.nan)
    seen = np.isfinite(c).any(axis=(1, 2))
    least[seen] = np.nanmin(c[seen], axis=(1, 2))
    return {"t": tr.t - lost_at, "rms": rms, "tk": log.t - lost_at, "clear": least}


def simulated() -> tuple[str, dict]:
    rows, curves = [], {p: [] for p in POLICIES}
    for policy, sets in POLICIES.items():
        for seed in range(5):
            s = load_formation(
                "formation-same-height", [*sets, f"faults.lose=[{{vehicle = {LOST}, at = {AT}}}]"],
                seed,
            )  # fmt: skip
            t0 = time.perf_counter()
            r = run_formation(s)
            wall = time.perf_counter() - t0
            m, tr = r.metrics, r.trajectory
            curves[policy].append(_series(r))
            if policy == "reassign":
                formed = _num(m["time_to_reformation"])
                moved = "—"
            else:
                formed = "—"
                k = np.searchsorted(tr.t, r.log.lost_at[0] - 1e-9)
                others = [i for i in range(tr.q.shape[1]) if i != LOST]
                moved = f"{np.linalg.norm(tr.q[k:, others] - tr.q[k, others], axis=2).max():.2f}"
            rows.append([
                policy, str(seed), _num(m["lost_at"][0]),
                _num(m["reassigned_at"][0]) if m["reassigned_at"] else "—",
                formed, _num(m["formation_rms_final"], 3, 100.0) if policy == "reassign" else "—",
                moved, _num(m["lost_sphere_min_clearance"], 3),
                str(m["lost_sphere_inside_steps"]), str(m["collision_steps"]), f"{wall:.1f}",
            ])  # fmt: skip
    head = ["on_loss", "seed", "lost at [s]", "re-assigned at [s]",
            "re-formed after [s]", "final RMS [cm]", "others moved at most [m]",
            "least body clearance from the lost sphere [m]", "body-inside steps",
            "collision frames", "wall [s]"]  # fmt: skip
    return _table(head, rows), curves


def grid() -> str:
    """Three scenarios (FMOA, and CAPT on the same-height one), seeds 0-2, vehicle ``seed``
    lost at 2 s or 5 s, 20 s flights: does every one re-form?"""
    rows = []
    for name, law in [("formation-same-height", "fmoa"), ("formation-same-height", "capt"),
                      ("formation-obstacle", "fmoa"), ("formation-layers", "fmoa")]:  # fmt: skip
        ms = []
        for seed in range(3):
            for at in (2.0, 5.0):
                s = load_formation(
                    name,
                    ["faults.on_loss=reassign", f"faults.lose=[{{vehicle = {seed}, at = {at}}}]",
                     "simulation.duration=20", f"guidance.law={law}"],
                    seed,
                )  # fmt: skip
                ms.append(run_formation(s).metrics)
        times = [m["time_to_reformation"] for m in ms]
        formed = [t for t in times if t is not None]
        finals = [m["formation_rms_final"] for m in ms if m["formation_rms_final"] is not None]
        clear = [m["lost_sphere_min_clearance"] for m in ms]
        clear = [c for c in clear if c is not None]
        rows.append([
            name, law, f"{len(formed)} of {len(ms)}",
            f"{min(formed):.2f}-{max(formed):.2f}" if formed else "—",
            f"{100 * max(finals):.3f}" if finals else "—",
            f"{min(clear):.3f}" if clear else "—",
            str(sum(m["lost_sphere_inside_steps"] for m in ms)),
            str(sum(m["collision_steps"] for m in ms)),
            str(sum(m["inside_steps"] for m in ms)),
        ])  # fmt: skip
    head = ["scenario", "law", "re-formed", "re-formed after [s]", "final RMS, largest [cm]",
            "least body clearance from a lost sphere [m]", "body-inside steps (lost sphere)",
            "collision frames", "body-inside frames (obstacles)"]  # fmt: skip
    return _table(head, rows)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def station(out: str, L: float) -> list[str]:
    port = free_port()
    d = {
        "name": "bench-reassign",
        "formation": {"table": "paper", "centre": [3.0, 3.0, 0.0], "L": L},
        "guidance": {"law": "fmoa", "rate": 20.0, "max_speed": 0.5},
        "simulation": {"duration": 40.0},
        "vehicle": [{"sysid": i + 1, "url": f"udpin:127.0.0.1:{port}"} for i in range(6)],
        "station": {"time_scale": SCALE, "link_rate": 1e6, "status_every": 0.0, "hold": 1.0,
                    "on_loss": "reassign", "set_params": {"FS_GCS_ENABLE": 5},
                    "origin": list(ORIGIN)},  # indoors: the simulated vehicles have no EKF origin
    }  # fmt: skip
    mission = mission_from_dict(d, "benchmark")
    t0 = time.perf_counter()
    run = fly_and_cut_a_radio(mission, port, out, make_clock("wall", SCALE))
    wall = time.perf_counter() - t0
    m, log, tr = run.result.metrics, run.result.log, run.result.trajectory
    losses = [e for e in run.station["events"] if e["what"] == "lost"]
    row = [f"{L:g}", ", ".join(str(v) for v in run.station["lost"]) or "none", str(len(losses)),
           f"{losses[0]['silence']:.3f}" if losses else "—",
           f"{m['reassigned_at'][0]:.2f}" if m["reassigned_at"] else "—",
           _num(m["time_to_reformation"]), _num(m["formation_rms_final"], 2, 100.0)]  # fmt: skip
    if log.lost_radius is not None and log.lost:
        c = lost_sphere_clearance(tr.t, tr.q, log.t, log.q, log.lost_radius) - log.body_radius
        rows = np.flatnonzero(np.isfinite(c).any(axis=(1, 2)))  # steps with a sphere and others
        first, last = c[rows[0]], c[rows[-1]]
        row += [
            f"{max(r for _, r in log.lost_sphere_list()):.2f}", str(int((first < 0).sum())),
            _num(m["lost_sphere_min_clearance"], 3), f"{float(np.nanmin(last)):.3f}"
            + ("" if rows[-1] == len(log.t) - 1 else " (before every one was lost)"),
        ]  # fmt: skip
    else:
        row += ["—"] * 4
    return [*row, str(m["collision_steps"]), f"{wall:.1f}"]


def _station_child(out: str, L: float, queue) -> None:
    try:
        queue.put(("ok", station(out, L)))
    except Exception as exc:  # noqa: BLE001 (a failed flight is a result to report)
        queue.put(("failed", traceback.format_exception_only(exc)[-1].strip()))


def stations(runs: int) -> tuple[str, list[str]]:
    """Each flight in a child process, stopped after ``TIMEOUT`` wall seconds (a flight that
    fails before the transit leaves ``fly_and_cut_a_radio`` waiting for it)."""
    rows, failures = [], []
    ctx = multiprocessing.get_context("fork")
    with tempfile.TemporaryDirectory() as tmp:
        for L in (2.0, 3.5):
            for k in range(runs):
                queue = ctx.Queue()
                child = ctx.Process(target=_station_child, args=(f"{tmp}/{L:g}-{k}", L, queue))
                child.start()
                try:
                    what, got = queue.get(timeout=TIMEOUT)
                except Empty:
                    what, got = "failed", f"no result after {TIMEOUT:g} s wall (stopped)"
                child.join(5.0)
                if child.is_alive():
                    child.kill()
                    child.join()
                if what == "ok":
                    rows.append(got)
                else:
                    failures.append(f"L = {L:g} m, flight {k + 1}: {got} (load {load()})")
                    print(f"station flight failed: {failures[-1]}", file=sys.stderr)
    head = ["L [m]", "lost to the mission (sysid, in order)", "loss events",
            "first declared after [s of silence]",
            "re-assigned at [s]", "re-formed after [s]", "final RMS [cm]",
            "lost spheres' largest radius [m]", "bodies inside the first when it appeared",
            "least body clearance from a lost sphere [m]", "the same at the end [m]",
            "collision frames", "wall [s]"]  # fmt: skip
    return (_table(head, rows) if rows else "(no flight finished)"), failures


def figure(curves: dict, path: Path) -> None:
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for seed, c in enumerate(curves["reassign"]):
        ax0.semilogy(c["t"], c["rms"], lw=1, label=f"seed {seed}")
    ax0.axhline(0.1, color="k", ls="--", lw=0.8, label="tolerance 0.1 m")
    ax0.axvline(0.0, color="0.5", lw=0.8)
    ax0.set(xlabel="time since the loss [s]",
            ylabel="formation RMS [m] (six, then the remaining five)",
            title="reassign: the five re-form", xlim=(-AT, None))  # fmt: skip
    ax0.legend()
    colours = {"reassign": "C0", "hold": "C1", "hold, cap 3 m": "C2"}
    for policy, cs in curves.items():
        for k, c in enumerate(cs):
            ax1.plot(c["tk"], c["clear"], color=colours[policy], lw=1,
                     label=policy if k == 0 else None)  # fmt: skip
    ax1.axhline(0.0, color="k", lw=0.8)
    ax1.set(xlabel="time since the loss [s]",
            ylabel="least body clearance from the lost sphere [m]",
            title="the others' bodies and the lost vehicle's sphere (seeds 0-4)")  # fmt: skip
    ax1.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("docs/results/link-loss.md"))
    ap.add_argument("--figure", type=Path, default=Path("docs/figures/link-loss.png"))
    ap.add_argument("--station-runs", type=int, default=2, help="flights per L (part 2)")
    ap.add_argument("--no-station", action="store_true", help="skip part 2")
    opts = ap.parse_args()
    started, t0, load0 = datetime.datetime.now(), time.perf_counter(), load()
    sim_table, curves = simulated()
    print("simulated: done", file=sys.stderr)
    grid_table = grid()
    print("grid: done", file=sys.stderr)
    figure(curves, opts.figure)
    if opts.no_station:
        station_text = "Not run this time (`--no-station`).\n"
    else:
        load_before = load()
        table, failures = stations(opts.station_runs)
        station_text = f"Load before these flights {load_before}, after {load()}.\n\n{table}\n" + (
            "\nFlights that gave no row (the error and the load when it came; a flight that "
            f"fails before the transit is stopped after {TIMEOUT:g} s):\n\n"
            + "\n".join(f"- {f}" for f in failures)
            + "\n"
            if failures
            else ""
        )
    figure_rel = Path("..") / opts.figure.relative_to("docs")
    cmd = " ".join(["PYTHONPATH=src python benchmarks/bench_link_loss.py", *sys.argv[1:]])
    text = f"""# Link loss

Written by `{cmd}` on {started:%Y-%m-%d %H:%M}, commit {commit()}, {time.perf_counter() - t0:.0f} s
wall, load {load0} at the start (1, 5, 15 min; this machine has 2 shared cores).

A vehicle's radio dies mid-transit ([the guide]({GUIDE})).
Every clearance from a lost vehicle's sphere is the other vehicles' bodies' (`body_radius`
about each centre, Iris 0.384 m): negative means a body inside the sphere. Times are from the
assignment (lost at, re-assigned at) and from the re-assignment (re-formed after: until the
RMS of the remaining vehicles stays below 0.1 m).

## Simulated, formation-same-height, vehicle {LOST} lost {AT:g} s after the assignment

`hold, cap 3 m` is `hold` with `--set guidance.lost_travel_cap=3`. The others moved: the most
any of them moved from where it was at the loss.

{sim_table}

![RMS and clearance after the loss]({figure_rel.as_posix()})

Left: the formation's RMS from its slots (all six before the loss, the remaining five on their
new slots after it), `reassign`, seeds 0-4. Right: the least clearance of any other vehicle's
body from the lost vehicle's sphere at each guidance step, every policy and seed (below 0: a
body inside). The wall column is this machine's, under the load above.

## Simulated, three scenarios, a loss at 2 s or 5 s

Vehicle `seed` lost at 2 s or 5 s, seeds 0-2 (6 flights per row), `on_loss = "reassign"`,
20 s flights:

{grid_table}

## Through the ground station (`flocking gcs`), on the wall clock

Six simulated ArduCopters (point-mass plant, one shared port, time x{SCALE:g}), max_speed
0.5 m/s, FMOA, `on_loss = "reassign"`, `FS_GCS_ENABLE 5`; vehicle 3's radio stopped once the
transit began (a vehicle 0.3 m from where it climbed to), `lost_timeout` 3 s,
`guid_timeout` {StationConfig.guid_timeout:g} s (the default, written to every vehicle: the lost
one flies on that long before it brakes, which caps its sphere); the paper
formation with L = 2 m (slots 2.31 m apart) and 3.5 m (4.04 m), 40 s missions. The clearances
are from the station's reported positions (point masses: the truth). Each row is one flight.
The station and the six vehicles run on the wall clock, at x{SCALE:g}, on this shared machine:
when the benchmark sees the transit begin and cuts the radio, when the station's loop declares
the loss (after `lost_timeout` of silence), and so how fast the lost vehicle was flying and
how large its sphere is when it appears, depend on the scheduling and the load; the rows are
what happened on these flights, not a mean, and two flights of one mission can differ. Only
vehicle 3's radio is stopped: any other vehicle lost to the mission, and loss events beyond
one (a vehicle declared lost, its link back, lost again), come from messages that reached the
station more than `lost_timeout` of mission time apart (at x{SCALE:g}, 3 s of mission time is
{3 / SCALE:g} s of wall time) while the processes waited for the CPU.

{station_text}"""
    opts.out.write_text(text)
    print(f"wrote {opts.out} and {opts.figure}", file=sys.stderr)


if __name__ == "__main__":
    main()
