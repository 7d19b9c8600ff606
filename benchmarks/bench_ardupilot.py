"""The same mission (the built-in `six-arducopter`: the paper's formation, outdoors, no
station.origin) on six `flocking sitl` vehicles and on six ArduCopter SITL instances, side by
side, at the same speed-up; writes docs/results/ardupilot.md (command, date, commit).

Both fleets start on the ground 2 m apart along East, each vehicle its own UDP port, and run
in their own processes (the `flocking sitl` fleet in a child process of this script), so the
CPU per vehicle is theirs alone. Truth: SITL's SIM_STATE on each instance's SERIAL1, and the
simulated fleet's true positions, sampled at 10 Hz of the vehicles' clock.

    PYTHONPATH=src python benchmarks/bench_ardupilot.py [--speedups 2,3,4]

With ``--speedups`` the ArduCopter mission is flown at each, and the speed-up the machine held
(the vehicles' clock over the wall clock) is reported too.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "ardupilot"))

from arducopter_sitl import (  # noqa: E402
    HOME,
    SPACING,
    SPEEDUP,
    ArduCopterFleet,
    TrueTrack,
    free_udp_port,
    skip_reason,
)
from missions import fleet_mission  # noqa: E402

from flocking.gcs.station import fly_mission  # noqa: E402
from provenance import busy_loops  # noqa: E402

N = 6
OUT = REPO / "docs" / "results" / "ardupilot.md"
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU [s] of process ``pid`` (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


# ---------------------------------------------------------------------- flocking sitl child
def serve_sitl(ports: list[int], speedup: float, truth_path: str) -> None:
    """Child process: six flocking sitl vehicles (quadrotor plant, an EKF origin of their own
    at HOME, as GPS) sending to ``ports``; on SIGTERM, their true room positions go to
    ``truth_path`` (npz: t [s vehicle clock], wall, q (k, n, 3))."""
    import signal

    from flocking.sitl.sim_vehicle import SimFleet

    positions = np.array([[k * SPACING, 0.0, 0.0] for k in range(len(ports))])
    fleet = SimFleet(
        [f"udpout:127.0.0.1:{p}" for p in ports], count=len(ports), positions=positions,
        time_scale=speedup, origin=HOME,
    ).start()  # fmt: skip
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    t, wall, q = [], [], []
    while not stop.is_set():
        t.append(fleet.now())
        wall.append(time.monotonic())
        q.append([fleet.room.pos_to_room(ap.q_true) for ap in fleet.autopilots])
        stop.wait(0.1 / speedup)
    fleet.stop()
    np.savez(truth_path, t=np.array(t), wall=np.array(wall), q=np.array(q))


class SitlFleet:
    """Looks like ArduCopterFleet to the mission: instances with a sysid and a url."""

    class _Inst:
        def __init__(self, sysid, port):
            self.sysid, self.port = sysid, port
            self.url = f"udpin:127.0.0.1:{port}"

    def __init__(self, speedup: float):
        self.speedup = speedup
        ports = [free_udp_port() for _ in range(N)]
        self.instances = [self._Inst(k + 1, p) for k, p in enumerate(ports)]
        self.truth = tempfile.mktemp(suffix=".npz", prefix="flocking-sitl-truth-")
        env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
        cmd = [sys.executable, __file__, "--serve-sitl", ",".join(map(str, ports)),
               "--speedup", str(speedup), "--truth", self.truth]  # fmt: skip
        self.proc = subprocess.Popen(cmd, env=env)

    def stop(self) -> dict:
        import signal

        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(30)
        d = dict(np.load(self.truth))
        os.unlink(self.truth)
        return d


# ---------------------------------------------------------------------- one run
def fly(kind: str, speedup: float, folder: Path, busy: int = 0, nice: int = 0, **station) -> dict:
    """One mission on a fresh fleet of ``kind``, with ``station`` keys overridden, beside
    ``busy`` busy loops (at CPU priority ``nice``) from the takeoff on; its figures."""
    track = None
    if kind == "arducopter":
        fleet = ArduCopterFleet(N, speedup=speedup).start()
        fleet.wait_ready()
        track = TrueTrack(fleet).start()
        pids = [inst.proc.pid for inst in fleet.instances]
    else:
        fleet = SitlFleet(speedup)
        pids = [fleet.proc.pid]
    try:
        mission = fleet_mission(fleet, **station)
        cpu0, wall0 = sum(cpu_seconds(p) for p in pids), time.monotonic()
        with busy_loops(busy, nice):
            run = fly_mission(mission, folder / kind)
        cpu1, wall1 = sum(cpu_seconds(p) for p in pids), time.monotonic()
    finally:
        if kind == "arducopter":
            track.stop()
            fleet.stop()
        else:
            truth = fleet.stop()
    m, log, fl = run.result.metrics, run.result.log, run.fleet
    end_wall = fl.wall_of(log.t[-1])
    if kind == "arducopter":
        room_origin = fleet.instances[0].home
        walls, q_all = track.fleet_positions(room_origin)
        boots = [b for _, b, _, _ in track.states[1]]
        held = (boots[-1] - boots[0]) / (track.states[1][-1][0] - track.states[1][0][0])
    else:
        walls, q_all = truth["wall"], truth["q"]
        held = float((truth["t"][-1] - truth["t"][0]) / (walls[-1] - walls[0]))
    q_end = q_all[int(np.argmin(np.abs(walls - end_wall)))]
    rms_true = float(np.sqrt(np.mean(np.sum((q_end - log.goals) ** 2, axis=1))))
    flying = walls >= fl.wall_of(log.t_start)
    gaps = np.linalg.norm(q_all[flying, :, None] - q_all[flying, None, :], axis=-1)
    gaps[:, np.arange(N), np.arange(N)] = np.inf
    st = run.station
    return {
        "kind": kind,
        "clock": st["clock"],
        "clock_held": st.get("clock_held"),
        "speedup": speedup,
        "speedup_held": float(held),
        "time_to_formation": m.get("time_to_formation"),
        "rms_reported": m["formation_rms_final"],
        "rms_true": rms_true,
        "min_sep_reported": m["min_separation"],
        "min_sep_true": float(gaps.min()),
        "setpoint_hz": st["setpoint_hz_achieved"],
        "takeoff": st["takeoff_time"],
        "landing": st["landing_time"],
        "lost": st["lost"],
        # [% of one core] per vehicle, over the flight (wall)
        "cpu_per_vehicle": 100.0 * (cpu1 - cpu0) / (wall1 - wall0) / N,
        "wall": wall1 - wall0,
    }


def fmt(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


def _pair(a: str, b: str, spec: str):
    return lambda r: f"{fmt(r[a], spec)} / {fmt(r[b], spec)}"


#: the page's columns: (heading, alignment, the cell of a row)
COLUMNS = [
    ("vehicles", "---", lambda r: r["kind"]),
    ("speed-up asked / held", "---:", lambda r: f"{r['speedup']:g} / {r['speedup_held']:.2f}"),
    ("time to formation [s]", "---:", lambda r: fmt(r["time_to_formation"], ".1f")),
    ("final RMS reported / true [m]", "---:", _pair("rms_reported", "rms_true", ".3f")),
    ("least separation reported / true [m]", "---:",
     _pair("min_sep_reported", "min_sep_true", ".2f")),
    ("setpoints [Hz]", "---:", lambda r: fmt(r["setpoint_hz"], ".2f")),
    ("takeoff [s]", "---:", lambda r: f"{r['takeoff']:.1f}"),
    ("landing [s]", "---:", lambda r: f"{r['landing']:.1f}"),
    ("CPU per vehicle [% core]", "---:", lambda r: f"{r['cpu_per_vehicle']:.1f}"),
    ("lost", "---", lambda r: f"{r['lost'] or '-'}"),
    ("flight wall [s]", "---:", lambda r: f"{r['wall']:.0f}"),
]  # fmt: skip


def table(rows: list[dict], columns=COLUMNS) -> str:
    """A markdown table of ``rows``, one column per entry of ``columns``."""
    lines = ["| " + " | ".join(c[0] for c in columns) + " |",
             "| " + " | ".join(c[1] for c in columns) + " |"]  # fmt: skip
    lines += ["| " + " | ".join(c[2](r) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--serve-sitl", help=argparse.SUPPRESS)
    p.add_argument("--truth", help=argparse.SUPPRESS)
    p.add_argument("--speedup", type=float, default=SPEEDUP)
    p.add_argument("--speedups", default=None, help="ArduCopter runs at each (e.g. 2,3,4)")
    p.add_argument("--out", default=str(OUT))
    a = p.parse_args()
    if a.serve_sitl:
        serve_sitl([int(x) for x in a.serve_sitl.split(",")], a.speedup, a.truth)
        return 0
    reason = skip_reason()
    if reason is not None:
        print(f"bench_ardupilot: {reason}", file=sys.stderr)
        return 2
    speedups = [float(x) for x in a.speedups.split(",")] if a.speedups else []
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("flocking-sitl", "arducopter"):
            rows.append(fly(kind, a.speedup, Path(tmp)))
            print(json.dumps(rows[-1]), flush=True)
        for s in speedups:
            if s != a.speedup:
                rows.append(fly("arducopter", s, Path(tmp)))
                print(json.dumps(rows[-1]), flush=True)
    load1 = os.getloadavg()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    cmd = "PYTHONPATH=src python benchmarks/bench_ardupilot.py" + (
        f" --speedups {a.speedups}" if a.speedups else ""
    )
    now = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    text = f"""# The mission on six `flocking sitl` vehicles and on six ArduCopter SITL

`{cmd}` ({now}, commit {commit}; this machine, 2 cores shared with other work, load average
{load0[0]:.1f} before and {load1[0]:.1f} after). The built-in mission `six-arducopter`
(the paper's formation, tolerance 0.1 m, hold 3 s, outdoors: each vehicle's own EKF origin),
the fleets 2 m apart along East, one UDP port each. Reported: the station's record of the
vehicles' LOCAL_POSITION_NED; true: the simulated physics (SITL's SIM_STATE, flocking sitl's
true state), at the end of the hold and over the flight from takeoff on. Speed-up held: the
vehicles' clock over the wall clock during the flight. CPU: the vehicles' processes only
(six ArduCopter processes; the one process of six `flocking sitl` vehicles), over the flight.

{table(rows)}
"""
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(text)
    print(f"wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
