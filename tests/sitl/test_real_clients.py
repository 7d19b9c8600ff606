"""The simulated vehicle against ground stations it did not write: MAVSDK (C++ core),
MAVProxy and dronekit each set GUIDED, arm, take off and land it. Skipped when the client is
not installed (``make test`` installs all three)."""

from __future__ import annotations

import contextlib
import importlib.util
import os
import queue
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from mavtest import ORIGIN, free_udp_port

# realtime: MAVSDK, dronekit and MAVProxy keep wall-clock timeouts of their own (MAVProxy is another
# process): the vehicles run on the wall clock at a mild x3, and the margins are wall seconds
pytestmark = pytest.mark.realtime

SCALE = 3.0  # these clients keep wall-clock timeouts; a mild speed-up only
# ArduCopter disarms a vehicle left armed on the ground for DISARM_DELAY (10 s: 3.3 s wall at
# x3); give slow client start-ups the same 10 wall seconds between arming and takeoff
PARAMS = {"DISARM_DELAY": 30}
ALT = 2.0


def wait(pred, seconds, what):
    end = time.monotonic() + seconds
    while not pred():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def hovering_at(fleet, alt, tol=0.05):
    s = fleet.snapshot()
    return abs(s.q[0, 2] - alt) <= tol and np.linalg.norm(s.v[0]) < 0.05


def landed_disarmed(fleet):
    s = fleet.snapshot()
    return not s.armed[0] and s.q[0, 2] == 0.0


def test_mavsdk_arms_takes_off_and_lands(fleets):
    mavsdk = pytest.importorskip("mavsdk")
    if not hasattr(mavsdk, "Mavsdk"):
        pytest.skip("needs the native MAVSDK binding (mavsdk>=4)")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = free_udp_port()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        fleet = fleets(
            f"udpout:127.0.0.1:{port}", count=1, time_scale=SCALE, origin=ORIGIN, params=PARAMS
        )
        system = sdk.first_autopilot(10.0)
        assert system is not None
        assert system.autopilot_type().name.lower().startswith("ardupilot")
        telemetry, action = Telemetry(system), Action(system)
        action.arm()
        wait(lambda: telemetry.armed(), 5, "MAVSDK sees armed")
        action.set_takeoff_altitude(ALT)
        action.takeoff()
        wait(lambda: hovering_at(fleet, ALT), 20, "hover at takeoff altitude")
        assert fleet.snapshot().mode[0] == "GUIDED"
        wait(
            lambda: abs(telemetry.position().relative_altitude_m - ALT) < 0.05,
            5,
            "MAVSDK's altitude",
        )
        assert telemetry.in_air()
        action.land()
        wait(lambda: landed_disarmed(fleet), 30, "landed and disarmed")
        wait(lambda: not telemetry.armed(), 5, "MAVSDK sees disarmed")
    finally:
        sdk.destroy()


def test_dronekit_guided_arm_takeoff_land(fleets):
    dronekit = pytest.importorskip("dronekit")
    port = free_udp_port()
    fleet = fleets(
        f"udpout:127.0.0.1:{port}", count=1, time_scale=SCALE, origin=ORIGIN, params=PARAMS
    )
    vehicle = dronekit.connect(
        f"udpin:127.0.0.1:{port}", wait_ready=True, timeout=30, heartbeat_timeout=30
    )
    try:
        assert vehicle.gps_0.fix_type == 3
        assert vehicle.parameters["FS_GCS_TIMEOUT"] == 5
        vehicle.mode = dronekit.VehicleMode("GUIDED")
        wait(lambda: vehicle.mode.name == "GUIDED", 5, "GUIDED")
        vehicle.armed = True
        wait(lambda: vehicle.armed, 5, "armed")
        vehicle.simple_takeoff(ALT)
        wait(lambda: hovering_at(fleet, ALT), 20, "hover at takeoff altitude")
        wait(
            lambda: abs(vehicle.location.global_relative_frame.alt - ALT) < 0.05,
            5,
            "dronekit's altitude",
        )
        vehicle.mode = dronekit.VehicleMode("LAND")
        wait(lambda: landed_disarmed(fleet), 30, "landed and disarmed")
        wait(lambda: not vehicle.armed, 5, "dronekit sees disarmed")
    finally:
        vehicle.close()


class MavproxyProcess:
    """MAVProxy in a child process, driven through its console (stdin) and read from stdout."""

    def __init__(self, port: int, cwd):
        env = dict(os.environ, MAVLINK20="1")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "MAVProxy.mavproxy",
                f"--master=udpin:127.0.0.1:{port}",
                "--no-state",
                "--mav20",
                "--default-modules=cmdlong,mode,arm,param",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            cwd=cwd,
        )
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        self.seen: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line)

    def expect(self, text: str, seconds: float):
        end = time.monotonic() + seconds
        while True:
            if any(text in s for s in self.seen):
                return
            left = end - time.monotonic()
            if left <= 0:
                raise AssertionError(f"MAVProxy never printed {text!r}: {self.seen[-20:]}")
            with contextlib.suppress(queue.Empty):
                self.seen.append(self.lines.get(timeout=left))

    def send(self, command: str):
        self.seen.clear()
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self):
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._reader.join(5)


def test_mavproxy_guided_arm_takeoff_land(fleets, tmp_path):
    if importlib.util.find_spec("MAVProxy") is None:
        pytest.skip("MAVProxy not installed")
    port = free_udp_port()
    mp = MavproxyProcess(port, tmp_path)
    try:
        fleet = fleets(
            f"udpout:127.0.0.1:{port}", count=1, time_scale=SCALE, origin=ORIGIN, params=PARAMS
        )
        mp.expect("online system 1", 60)
        mp.send("mode GUIDED")
        mp.expect("DO_SET_MODE: ACCEPTED", 10)
        mp.send("arm throttle")
        mp.expect("COMPONENT_ARM_DISARM: ACCEPTED", 10)
        mp.send(f"takeoff {ALT}")
        mp.expect("NAV_TAKEOFF: ACCEPTED", 10)
        wait(lambda: hovering_at(fleet, ALT), 20, "hover at takeoff altitude")
        mp.send("mode LAND")
        mp.expect("DISARMED", 40)
        assert landed_disarmed(fleet)
    finally:
        mp.close()
