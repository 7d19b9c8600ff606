"""`flocking sitl --camera` and `flocking gcs` as two processes on the wall clock (issue 19,
part 4): the vehicles' frames cross the loopback on video ports of their own, the station
detects the sphere in them and the guidance avoids it.

realtime: both processes run on their own wall clocks, so the margins are wall seconds; the
cameras run at 15 fps and the clocks at x0.5 so that three cameras' rendering (in `flocking
sitl`) and detection (in `flocking gcs`) take well under one core of this machine. What is
asserted does not depend on the load: the frames' stamps are simulated time, the detector
works on those, and the flight is judged on the true sphere.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from stationtest import ORIGIN

from flocking.scenarios.toml_io import dumps
from mavtest import free_udp_port

pytest.importorskip("cv2")

SRC = str(Path(__file__).resolve().parents[2] / "src")
N = 3
SCALE = 0.5
FPS = 15.0
SPHERE = ((4.2, 4.0, 2.0), 0.5)  # on the middle vehicle's path


def _consecutive_ports(n: int) -> int:
    """A base port whose next ``n - 1`` ports were free too (``--port-each`` counts up)."""
    import socket

    for _ in range(20):
        base = free_udp_port()
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no run of free ports")


def _mission(url_base: int, video_base: int) -> dict:
    return {
        "name": "camera-two-processes",
        "formation": {"table": "paper", "L": 2.0, "beta_deg": 30.0, "H0": 2.0,
                      "centre": [7.0, 4.0, 0.0], "heading_deg": 0.0},
        "vehicles": {"region": [[0.5, 2.5, 1.5], [1.5, 5.5, 2.5]]},
        "guidance": {"law": "fmoa", "max_speed": 1.0},
        "obstacles": {"spheres": [{"center": list(SPHERE[0]), "radius": SPHERE[1]}]},
        "perception": {"camera": "on", "margin": 0.3, "fps": FPS},
        "simulation": {"duration": 20.0, "tolerance": 0.15},
        "vehicle": [
            {"sysid": i + 1, "url": f"udpin:127.0.0.1:{url_base + i}",
             "video": f"127.0.0.1:{video_base + i}"}
            for i in range(N)
        ],
        "station": {
            "time_scale": SCALE, "setpoint_hz": 10.0, "telemetry_hz": 10.0, "link_rate": 1e6,
            "lost_timeout": 3.0, "on_loss": "hold", "loss_hold": 2.0, "takeoff_altitude": 2.0,
            "hold": 1.0, "status_every": 0.0, "discover_timeout": 20.0,
            "set_params": {"FS_GCS_ENABLE": 5}, "origin": list(ORIGIN),
            "signing_key_file": "off",
        },
    }  # fmt: skip


@pytest.mark.realtime
def test_sitl_cameras_and_the_station_fly_as_two_processes(tmp_path):
    url_base, video_base = _consecutive_ports(N), _consecutive_ports(N)
    mission = tmp_path / "mission.toml"
    mission.write_text(dumps(_mission(url_base, video_base)))
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    sitl = [sys.executable, "-m", "flocking.cli", "sitl", "--count", str(N), "--port-each",
            "--connect", f"udpout:127.0.0.1:{url_base}", "--plant", "point",
            "--time-scale", str(SCALE), "--grid-columns", "1", "--grid-at", "1,3",
            "--spacing", "1", "--status-every", "0", "--param", "FS_GCS_ENABLE=5",
            "--camera", "--world", str(mission), "--video-to", f"127.0.0.1:{video_base}",
            "--camera-fps", str(FPS), "--camera-seed", "7"]  # fmt: skip
    gcs = [sys.executable, "-m", "flocking.cli", "gcs", str(mission), "--out", str(tmp_path / "o")]
    vehicles = subprocess.Popen(sitl, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
    station = None
    try:
        station = subprocess.Popen(gcs, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True)  # fmt: skip
        out, err = station.communicate(timeout=240)
        assert station.returncode == 0, err[-2000:]
    finally:
        for p in (station, vehicles):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(5)
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    st = metrics["station"]
    # every vehicle's frames came on its own port, whole, and were matched and detected
    for i, v in enumerate(st["video"]):
        assert v["sysid"] == i + 1 and v["address"] == f"127.0.0.1:{video_base + i}"
        assert v["corrupt"] == v["foreign"] == v["mismatched"] == 0
        assert v["processed"] > 5 * FPS  # more than five simulated seconds of video
    # the sphere only the cameras report reached the guidance, and no body touched it
    assert metrics["perception_camera"] == "on"
    assert metrics["perception_sphere_known_at"][0] is not None, metrics
    assert metrics["inside_steps"] == 0 and metrics["min_clearance"] > 0.0, (
        f"a body inside the true sphere ({metrics['inside_steps']} frames, least clearance "
        f"{metrics['min_clearance']:.3f} m)"
    )
    assert metrics["time_reached_observed"] is not None
