"""Every option of every subcommand under abuse (issue 20): one line naming it, exit 2, nothing
written; and the vehicle side's runtime failures: one line naming the URL, exit 1.

:data:`CASES` holds hostile values for each option and positional argument of each registered
subcommand; :func:`test_every_option_has_hostile_cases` walks the parser
(``flocking.cli.subcommands()`` and each subparser's actions), so that a new option or a new
subcommand without hostile cases here fails the suite.

The special files: ``fifo.toml`` a FIFO with no writer (reading it would block forever),
``zero.toml`` a symlink to ``/dev/zero`` (endless), ``loop.toml`` a symlink loop, ``huge.toml``
a 17 MB sparse file, ``bin.toml`` bytes that are not UTF-8. Every command runs in a process
forked from a warm interpreter (:class:`hostile_helpers.WarmCLI`) and is killed after
:data:`TIMEOUT` seconds, so no case can hang the suite.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys

import pytest

from cli_helpers import TINY
from flocking.cli import build_parser, subcommands
from hostile_helpers import WarmCLI, assert_refused, env, tree

pytest.importorskip("pymavlink")

TIMEOUT = 30  # [s] per command; each refusal here takes well under a second

SPECIAL = ["fifo.toml", "zero.toml", "loop.toml", "huge.toml", "bin.toml", "missing.toml"]
KEYS = ["fifo.toml", "zero.toml", "loop.toml", "huge.toml", "bin.toml", "empty.key", "adir"]


def _files(flag: str, names=SPECIAL) -> list:
    return [([flag, n], [flag]) for n in names]


def _flag(flag: str) -> list:
    """A flag that takes no value, given one."""
    return [([f"{flag}=1"], [flag, "ignored explicit argument"])]


SITL_BASE = ["--duration", "0.1", "--status-every", "0"]

#: command -> option (or positional dest) -> [(extra args, needles in the refusal)].
#: ``BASE[command]`` is added first; the extra args follow.
CASES: dict[str, dict[str, list]] = {
    "run": {
        "scenario": [([n], [n]) for n in SPECIAL],
        "--algorithm": [(["--algorithm", "nope"], ["--algorithm"])],
        "--seed": [(["--seed", "-1"], ["--seed"]), (["--seed", "abc"], ["--seed"])],
        "--set": [(["--set", "nonsense"], ["--set nonsense"]),
                  (["--set", "simulation.dt=nan"], ["simulation.dt"])],
        "--record-every": [(["--record-every", "0"], ["--record-every"]),
                           (["--record-every", "1e3"], ["--record-every"])],
        "--out": [(["--out", "afile"], ["--out"])],
        "--no-plot": _flag("--no-plot"),
        "--quiet": _flag("--quiet"),
        "--help": _flag("--help"),
    },
    "scenarios": {
        "name": [([n], [n]) for n in SPECIAL],
        "--help": _flag("--help"),
    },
    "animate": {
        "run_dir": [(["adir"], ["adir"]), (["fifo.toml"], ["fifo.toml"])],
        "--out": [(["--out", "x.avi"], ["--out"])],
        "--fps": [(["--fps", "0"], ["--fps"]), (["--fps", "nan"], ["--fps"])],
        "--help": _flag("--help"),
    },
    "compare": {
        "scenarios": [([n], [n]) for n in SPECIAL],
        "--algorithms": [(["--algorithms", ""], ["--algorithms"]),
                         (["--algorithms", "nope"], ["nope"])],
        "--seeds": [(["--seeds", "0"], ["--seeds"]), (["--seeds", "x"], ["--seeds"])],
        "--set": [(["--set", "nonsense"], ["--set nonsense"])],
        "--out": [(["--out", "afile"], ["--out"])],
        "--workers": [(["--workers", "0"], ["--workers"])],
        "--scheduler": [(["--scheduler", "notaurl"], ["--scheduler"])],
        "--quiet": _flag("--quiet"),
        "--help": _flag("--help"),
    },
    "sweep": {
        "spec": [([n], [n]) for n in SPECIAL],
        "--out": [(["--out", "afile"], ["--out"])],
        "--workers": [(["--workers", "-1"], ["--workers"])],
        "--scheduler": [(["--scheduler", "notaurl"], ["--scheduler"])],
        "--quiet": _flag("--quiet"),
        "--help": _flag("--help"),
    },
    "demo": {
        "--out": [(["--out", "afile"], ["--out"])],
        "--seeds": [(["--seeds", "0"], ["--seeds"])],
        "--quiet": _flag("--quiet"),
        "--help": _flag("--help"),
    },
    "localize": {
        "--layout": [(["--layout", "nope"], ["nope"])]
        + [(["--layout", n], [n]) for n in SPECIAL[:5]],
        "--sigma": [(["--sigma", "-1"], ["--sigma"]), (["--sigma", "nan"], ["--sigma"])],
        "--trials": [(["--trials", "0"], ["--trials"])],
        "--methods": [(["--methods", "nope"], ["nope"])],
        "--seed": [(["--seed", "-1"], ["--seed"])],
        "--out": [(["--out", "afile"], ["--out"])],
        "--bias": [(["--bias", "nan"], ["--bias"])],
        "--clock-offset-ns": [(["--clock-offset-ns", "inf"], ["--clock-offset-ns"])],
        "--nlos-prob": [(["--nlos-prob", "2"], ["--nlos-prob"])],
        "--nlos-mean": [(["--nlos-mean", "-1"], ["--nlos-mean"])],
        "--drop-prob": [(["--drop-prob", "1"], ["--drop-prob"])],
        "--margin": [(["--margin", "nan"], ["--margin"])],
        "--phi": [(["--phi", "nan"], ["--phi"])],
        "--theta": [(["--theta", "nan"], ["--theta"])],
        "--omega": [(["--omega", "nan"], ["--omega"])],
        "--f-scale": [(["--f-scale", "-1"], ["--f-scale"])],
        "--no-map": _flag("--no-map"),
        "--map-height": [(["--map-height", "nan"], ["--map-height"])],
        "--map-resolution": [(["--map-resolution", "0"], ["--map-resolution"])],
        "--map-trials": [(["--map-trials", "0"], ["--map-trials"])],
        "--quiet": _flag("--quiet"),
        "--help": _flag("--help"),
    },
    "formation": {
        "scenario": [([n], [n]) for n in SPECIAL],
        "--seed": [(["--seed", "-1"], ["seed"]), (["--seed", "1.5"], ["--seed"])],
        "--set": [
            (["--set", "nonsense"], ["--set nonsense"]),
            (["--set", "simulation.duration=1e12"], ["simulation.duration"]),
            (["--set", "simulation.physics_hz=1000000000"], ["simulation.physics_hz", "100000"]),
            (["--set", "vehicles.count=500500"], ["vehicles.count", "1000"]),
            (["--set", "formation.L=1e300"], ["formation.L", "1e+09"]),
            (["--set", "formation.centre=[1e300, 0, 0]"], ["formation.centre"]),
            (["--set", "obstacles.spheres=[{center=[1e300, 0, 0], radius=1.0}]"],
             ["obstacles.spheres[0].center"]),
            (["--set", "vehicles.region=[[0, 0, 0], [1, 1, 1]]"], ["vehicles.region"]),
        ],
        "--out": [(["--out", "afile"], ["--out"])],
        "--no-plot": _flag("--no-plot"),
        "--list": _flag("--list"),
        "--help": _flag("--help"),
        "--ui": _flag("--ui"),
        "--ui-speed": [(["--ui", "--ui-speed", v], ["--ui-speed"]) for v in ("nan", "-1", "x")],
        "--ui-port": [(["--ui", "--ui-port", v], ["--ui-port"]) for v in ("99999", "-1")],
        "--ui-host": [(["--ui", "--ui-host", "0.0.0.0"], ["--ui-host", "--ui-token"])],
        "--ui-token": [(["--ui", "--ui-token", "short"], ["--ui-token", "16"])],
    },
    "sitl": {
        "--count": [(["--count", n], ["--count", "1..255"])
                    for n in ("0", "-1", "256", "1000000", "abc", "1.5")],
        "--connect": [(["--connect", u], ["--connect"]) for u in (
            "", "nonsense", "tcp:", "udpout:127.0.0.1", "udpout::14550", "udpout:127.0.0.1:0",
            "udpout:127.0.0.1:65536", "udpout:127.0.0.1:99999", "udpout:127.0.0.1:x")]
        + [(["--connect", "udpin:127.0.0.1:14550", "--count", "2"], ["--connect", "share"])],
        "--port-each": _flag("--port-each") + [
            (["--port-each", "--connect", "udpout:127.0.0.1:65535", "--count", "2"],
             ["--port-each", "65535"]),
            (["--port-each", "--connect", "/dev/ttyUSB0", "--count", "2"], ["--port-each"])],
        "--sysid": [(["--sysid", n], ["--sysid", "1..255"]) for n in ("0", "256", "-1", "x")]
        + [(["--sysid", "250", "--count", "10"], ["--sysid/--count", "255"]),
           (["--sysid", "255", "--count", "2"], ["--sysid/--count", "255"])],
        "--time-scale": [(["--time-scale", v], ["--time-scale", "(0, 100]"])
                         for v in ("0", "-1", "nan", "inf", "1e9", "abc")],
        "--spacing": [(["--spacing", v], ["--spacing"]) for v in ("0", "-1", "nan", "1e300")],
        "--grid-at": [(["--grid-at", v], ["--grid-at", "X,Y"])
                      for v in ("nan,nan", "1", "1,2,3", "a,b", "1e300,0")],
        "--grid-columns": [(["--grid-columns", v], ["--grid-columns", "1..255"])
                           for v in ("0", "-1", "256", "1.5", "x")],
        "--wsn": _files("--wsn", SPECIAL) + [(["--wsn", "floor-2d"], ["--wsn", "3D"]),
                                             (["--wsn", "nope"], ["--wsn", "nope"])],
        "--wsn-sigma": [(["--wsn", "box", "--wsn-sigma", v], ["--wsn-sigma"])
                        for v in ("0", "-1", "nan", "1e9")]
        + [(["--wsn-sigma", "0.1"], ["--wsn-sigma", "needs --wsn"])],
        "--wsn-rate": [(["--wsn-rate", v], ["--wsn-rate"]) for v in ("0", "-1", "nan", "1e9")],
        "--wsn-seed": [(["--wsn-seed", v], ["--wsn-seed"]) for v in ("-1", "x", str(2**64))],
        "--origin": [(["--origin", v], ["--origin"]) for v in (
            "91,0,0", "0,181,0", "nan,nan,nan", "1,2", "a,b,c", "0,0,1e9")],
        "--room-yaw": [(["--room-yaw", v], ["--room-yaw"]) for v in ("nan", "inf", "1e9")],
        "--param": [(["--param", v], ["--param"]) for v in (
            "FOO", "=1", "NOPE=1", "FS_GCS_ENABLE=300", "FS_GCS_ENABLE=1.5", "GUID_TIMEOUT=nan",
            "SYSID_MYGCS=abc")],
        "--signing-key-file": _files("--signing-key-file", KEYS),
        "--camera": _flag("--camera"),
        "--video-to": [(["--camera", "--video-to", v], ["--video-to"]) for v in (
            "", "nohost", ":15600", "127.0.0.1:0", "127.0.0.1:99999", "127.0.0.1:x")]
        + [(["--camera", "--video-to", "127.0.0.1:65535", "--count", "2"],
            ["--video-to", "65535"]),
           (["--video-to", "127.0.0.1:15700"], ["--video-to", "needs --camera"])],
        "--world": [(["--camera", "--world", n], ["--world", n]) for n in SPECIAL]
        + [(["--camera", "--world", "nope"], ["--world", "nope", "built-in"]),
           (["--camera", "--world", "bad-sphere.toml"], ["obstacles.spheres[0].radius"]),
           (["--world", "formation-camera"], ["--world", "needs --camera"])],
        "--camera-size": [(["--camera", "--camera-size", v], ["--camera-size", "WxH"])
                          for v in ("0x120", "160x0", "0x0", "160", "axb", "5000x10", "")],
        "--camera-fov": [(["--camera", "--camera-fov", v], ["--camera-fov", "(0, 180)"])
                         for v in ("0", "180", "270.5", "-1", "nan", "inf", "x")],
        "--camera-fps": [(["--camera", "--camera-fps", v], ["--camera-fps"])
                         for v in ("0", "-30", "nan", "inf", "1e9")],
        "--camera-noise": [(["--camera", "--camera-noise", v], ["--camera-noise"])
                           for v in ("-0.1", "nan", "inf", "1e9")],
        "--camera-seed": [(["--camera", "--camera-seed", v], ["--camera-seed"])
                          for v in ("-1", "x", str(2**64))]
        + [(["--camera-seed", "3"], ["--camera-seed", "needs --camera"])],
        "--plant": [(["--plant", "nope"], ["--plant"])],
        "--duration": [(["--duration", v], ["--duration"]) for v in ("0", "-1", "nan", "inf")],
        "--status-every": [(["--status-every", v], ["--status-every"])
                           for v in ("-1", "nan", "inf")],
        "--help": _flag("--help"),
    },
    "gcs": {
        "mission": [([n], [n]) for n in SPECIAL[:5]] + [(["missing"], ["missing"])],
        "--out": [(["--out", "afile"], ["--out"])],
        "--set": [
            (["--set", "station.sysid=256"], ["station.sysid", "255"]),
            (["--set", "station.sysid=0"], ["station.sysid"]),
            (["--set", "station.component=256"], ["station.component", "255"]),
            (["--set", "station.time_scale=0"], ["station.time_scale"]),
            (["--set", "station.time_scale=1e9"], ["station.time_scale", "100"]),
            (["--set", "station.setpoint_hz=1e9"], ["station.setpoint_hz"]),
            (["--set", "station.discover_timeout=1e12"], ["station.discover_timeout"]),
            (["--set", "station.room_yaw_deg=1e9"], ["station.room_yaw_deg"]),
            (["--set", "station.link_rate=7200"], ["radio budget", "7200"]),
            # GUID_TIMEOUT: ArduCopter's range, and only through its own key
            *[(["--set", f"station.guid_timeout={v}"], ["station.guid_timeout"])
              for v in ("0", "0.05", "5.5", "-1", "nan", "inf", "'x'")],
            (["--set", "station.set_params.GUID_TIMEOUT=1"], ["station.guid_timeout"]),
            # the mission clock: one of the two, as a string
            (["--set", "station.clock=gps"], ["station.clock", "wall, vehicles"]),
            (["--set", "station.clock=1"], ["station.clock", "must be a string"]),
            # issue 19's bad cameras and video links, before anything is opened
            (["--set", "perception.width=0"], ["perception.width", "> 0"]),
            (["--set", "perception.height=-120"], ["perception.height", "> 0"]),
            (["--set", "perception.hfov_deg=180"], ["perception.hfov_deg", "(0, 180)"]),
            (["--set", "perception.fps=0"], ["perception.fps", "> 0"]),
            (["--set", "perception.noise_sigma=-0.1"], ["perception.noise_sigma", ">= 0"]),
            (["--set", "perception.camera=on"], ["vehicle[0].video", "HOST:PORT"]),
            (["--set", "station.video_timeout=0"], ["station.video_timeout"]),
            (["--set", "station.video_timeout=1e9"], ["station.video_timeout", "3600"]),
            (["--set", "station.video_link_rate=-1"], ["station.video_link_rate"]),
            (["--set", "nonsense"], ["--set nonsense"]),
        ] + [(["--set", f"station.signing_key_file={n}"], ["station.signing_key_file"])
             for n in KEYS],
        "--list": _flag("--list"),
        "--help": _flag("--help"),
        "--ui": _flag("--ui"),
        "--ui-port": [(["--ui", "--ui-port", v], ["--ui-port"]) for v in ("99999", "-1", "x")],
        "--ui-host": [(["--ui", "--ui-host", "0.0.0.0"], ["--ui-host", "--ui-token"]),
                      (["--ui", "--ui-host", ""], ["--ui-host"])],
        "--ui-token": [(["--ui", "--ui-token", "short"], ["--ui-token", "16"])],
    },
    "view": {
        "run_dirs": [(["missing"], ["missing", "no such folder"]),
                     (["adir"], ["adir", "not a run folder"])]
                    + [([n], [n]) for n in SPECIAL[:3]],
        "--port": [(["--port", v], ["--port"]) for v in ("99999", "-1", "x")],
        "--host": [(["--host", "0.0.0.0"], ["--host", "--token"]), (["--host", ""], ["--host"])],
        "--token": [(["--token", "short"], ["--token", "16"])],
        "--help": _flag("--help"),
    },
}  # fmt: skip

#: arguments each command is given before the hostile ones (a positional the case replaces is
#: left out: see :func:`_args`)
BASE = {
    "run": ["tiny.toml", "--out", "o", "--quiet", "--no-plot"],
    "scenarios": ["tiny.toml"],
    "animate": ["adir", "--out", "o.gif"],
    "compare": ["tiny.toml", "--seeds", "1", "--out", "o", "--quiet", "--workers", "1"],
    "sweep": ["sweep.toml", "--out", "o", "--quiet", "--workers", "1"],
    "demo": ["--out", "o", "--quiet"],
    "localize": ["--trials", "5", "--out", "o", "--quiet"],
    "formation": ["formation-same-height", "--out", "o", "--no-plot"],
    "sitl": SITL_BASE,
    "gcs": ["mission.toml", "--out", "o"],
    "view": ["adir"],
}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _names(sp: argparse.ArgumentParser) -> list[str]:
    out = []
    for a in sp._actions:
        long = [o for o in a.option_strings if o.startswith("--")]
        out.append(long[0] if long else (a.option_strings[0] if a.option_strings else a.dest))
    return out


def _positionals(name: str) -> set[str]:
    return {a.dest for a in _subparsers()[name]._actions if not a.option_strings}


def test_every_option_has_hostile_cases():
    """A new subcommand, option or positional argument needs hostile cases in CASES."""
    missing = []
    for name, sp in _subparsers().items():
        for opt in _names(sp):
            if not CASES.get(name, {}).get(opt):
                missing.append(f"{name} {opt}")
    assert not missing, f"no hostile cases for: {', '.join(missing)}"
    assert set(CASES) == set(subcommands()), "CASES lists a subcommand that is not registered"


def _all_cases():
    for name, options in CASES.items():
        for opt, cases in options.items():
            for k, (extra, needles) in enumerate(cases):
                yield pytest.param(name, opt, extra, needles, id=f"{name} {opt} {k}")


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    runner = WarmCLI(tmp_path_factory.mktemp("warm-io"))
    yield runner
    runner.close()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _mission(port: int, **station) -> str:
    from flocking.gcs.mission_file import builtin_missions  # noqa: F401 (the extra is there)
    from flocking.scenarios.toml_io import dumps

    d = {
        "name": "hostile",
        "simulation": {"duration": 5.0},
        "vehicle": [{"sysid": i + 1, "url": f"udpin:127.0.0.1:{port}"} for i in range(6)],
        "station": {"time_scale": 1.0, "link_rate": 1e6, "set_params": {"FS_GCS_ENABLE": 5},
                    "discover_timeout": 0.5, **station},
    }  # fmt: skip
    return dumps(d)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """Inputs good and bad, built once (FIFOs, devices, loops, huge and non-UTF-8 files)."""
    root = tmp_path_factory.mktemp("options")
    (root / "tiny.toml").write_text(TINY.replace("duration = 15.0", "duration = 2.0"))
    (root / "sweep.toml").write_text('scenarios = ["tiny.toml"]\nseeds = 1\n')
    (root / "bin.toml").write_bytes(b"\xff\xfe\x00x = 1\n")
    (root / "empty.key").write_bytes(b"")
    (root / "afile").write_text("x")
    (root / "adir").mkdir()
    os.mkfifo(root / "fifo.toml")
    os.symlink("/dev/zero", root / "zero.toml")
    os.symlink("loop.toml", root / "loop.toml")
    with open(root / "huge.toml", "wb") as fh:
        fh.truncate(17 * 2**20)
    (root / "mission.toml").write_text(_mission(free_udp_port()))
    (root / "bad-sphere.toml").write_text(
        "[[obstacles.spheres]]\ncenter = [1.0, 2.0, 3.0]\nradius = -1.0\n"
    )
    return root


def _args(name: str, opt: str, extra: list[str]) -> list[str]:
    base = list(BASE[name])
    if opt in _positionals(name) and base and not base[0].startswith("-"):
        base = base[1:]  # the case gives the positional itself
    return [name, *base, *extra]


@pytest.mark.parametrize("name, opt, extra, needles", list(_all_cases()))
def test_hostile_option(warm, workspace, name, opt, extra, needles):
    before = tree(workspace)
    res = warm(*_args(name, opt, extra), cwd=workspace, timeout=TIMEOUT)
    assert res.returncode != -14, "the command hung (killed after the timeout)"
    assert_refused(res, *needles)
    assert tree(workspace) == before, "a refused command left something behind"


# --- runtime failures that are not the user's input: one line naming the URL, exit 1 --------
def _failed(res, *needles) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in res.stderr, res.stderr
    assert res.returncode == 1, (res.returncode, res.stderr)
    assert len(lines) == 1 and lines[0].startswith("flocking: error: "), res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture()
def taken_udp_port():
    """A UDP port bound by another program (without SO_REUSEADDR)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


@pytest.fixture()
def refusing_tcp_port():
    """A TCP port where nothing listens (bound, never listening: connections are refused)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


def test_sitl_port_in_use(warm, workspace, taken_udp_port):
    url = f"udpin:127.0.0.1:{taken_udp_port}"
    _failed(warm("sitl", "--connect", url, *SITL_BASE, cwd=workspace), url, "in use")


def test_sitl_connection_refused(warm, workspace, refusing_tcp_port):
    url = f"tcp:127.0.0.1:{refusing_tcp_port}"
    _failed(warm("sitl", "--connect", url, *SITL_BASE, cwd=workspace), url, "refused")


def test_sitl_unknown_host(warm, workspace):
    url = "udpout:no-such-host.invalid:14550"
    _failed(warm("sitl", "--connect", url, *SITL_BASE, cwd=workspace), url, "unknown host")


@pytest.mark.parametrize("what", ["in use", "refused", "not heard"])
def test_gcs_runtime_failures_write_nothing(warm, tmp_path, taken_udp_port, refusing_tcp_port,
                                            what):  # fmt: skip
    port = free_udp_port()
    text = _mission(port)
    url = {"in use": f"udpin:127.0.0.1:{taken_udp_port}",
           "refused": f"tcp:127.0.0.1:{refusing_tcp_port}"}.get(what)  # fmt: skip
    if url is not None:
        text = text.replace(f"udpin:127.0.0.1:{port}", url)
    (tmp_path / "m.toml").write_text(text)
    before = tree(tmp_path)
    res = warm("gcs", "m.toml", "--out", "o", cwd=tmp_path, timeout=TIMEOUT)
    line = _failed(res)
    assert what.split()[-1] in line
    assert "udpin:127.0.0.1" in line or "tcp:127.0.0.1" in line  # names the URL
    assert tree(tmp_path) == before, "a failed station left its folder or .tlog behind"


def test_gcs_refuses_a_busy_folder(warm, tmp_path):
    from flocking.base.outdir import folder_lock

    (tmp_path / "m.toml").write_text(_mission(free_udp_port()))
    (tmp_path / "o").mkdir()
    with folder_lock(tmp_path / "o"):
        res = warm("gcs", "m.toml", "--out", "o", cwd=tmp_path, timeout=TIMEOUT)
    assert_refused(res, "--out", "another flocking process")
    assert list((tmp_path / "o").iterdir()) == []


def test_formation_locks_its_folder_and_cleans_stale_temporaries(warm, tmp_path):
    from flocking.base.outdir import folder_lock

    out = tmp_path / "o"
    out.mkdir()
    with folder_lock(out):
        res = warm("formation", "formation-same-height", "--out", "o", "--no-plot",
                   "--set", "simulation.duration=0.5", cwd=tmp_path, timeout=TIMEOUT)  # fmt: skip
    assert_refused(res, "--out", "another flocking process")
    stale = out / ".flight.png.abc123.tmp.png"  # what a killed run's figure writer leaves
    stale.write_bytes(b"partial")
    res = warm("formation", "formation-same-height", "--out", "o", "--no-plot",
               "--set", "simulation.duration=0.5", cwd=tmp_path, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert not stale.exists() and (out / "complete.json").exists()


# --- threads: never a traceback ---------------------------------------------------------------
THREAD_FAULT = r"""
import logging, sys, threading
import flocking.cli
flocking.cli._quiet_threads()
def boom():
    raise ZeroDivisionError("division by zero in the physics")
t = threading.Thread(target=boom, name="sim physics"); t.start(); t.join()
try:
    1 / 0
except ZeroDivisionError:
    logging.getLogger("flocking.sitl.sim_vehicle").exception("simulated fleet physics stopped")
"""


def test_a_thread_fault_is_one_line_each():
    res = subprocess.run([sys.executable, "-c", THREAD_FAULT], capture_output=True, text=True,
                         env=env(), timeout=TIMEOUT)  # fmt: skip
    lines = res.stderr.splitlines()
    assert "Traceback" not in res.stderr, res.stderr
    assert len(lines) == 2, res.stderr
    assert lines[0].startswith("flocking: error: sim physics stopped: ZeroDivisionError")
    assert lines[1].startswith("flocking: error: simulated fleet physics stopped: ZeroDivision")


SITL_FAULT = r"""
import sys
from flocking.sitl import sim_vehicle
sim_vehicle.SimFleet.step = lambda self: 1 / 0  # a fault in the physics thread
import flocking.cli
sys.exit(flocking.cli.main(sys.argv[1:]))
"""


def test_sitl_physics_fault_stops_with_one_line():
    """A fault in the physics thread ends `flocking sitl` with exit 1 and one line."""
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    res = subprocess.run(
        [sys.executable, "-c", SITL_FAULT, "sitl", "--plant", "point", "--connect", url,
         "--duration", "20", "--status-every", "0"],
        capture_output=True, text=True, env=env(), timeout=TIMEOUT,
    )  # fmt: skip
    line = _failed(res, "physics", "ZeroDivisionError")
    assert "stopped" in line


# --- issue 19: the station's video links ----------------------------------------------------
def _camera_mission(port: int, video_ports: list[int], **station) -> str:
    from flocking.scenarios.toml_io import dumps

    d = {
        "name": "hostile-camera",
        "simulation": {"duration": 5.0},
        "perception": {"camera": "on"},
        "vehicle": [{"sysid": i + 1, "url": f"udpin:127.0.0.1:{port}",
                     "video": f"127.0.0.1:{v}"} for i, v in enumerate(video_ports)],
        "station": {"time_scale": 1.0, "link_rate": 1e6, "set_params": {"FS_GCS_ENABLE": 5},
                    "discover_timeout": 0.5, **station},
    }  # fmt: skip
    return dumps(d)


def test_gcs_video_port_in_use_is_refused_before_anything_opens(warm, tmp_path, taken_udp_port):
    pytest.importorskip("cv2")
    ports = [free_udp_port() for _ in range(5)] + [taken_udp_port]
    (tmp_path / "m.toml").write_text(_camera_mission(free_udp_port(), ports))
    before = tree(tmp_path)
    res = warm("gcs", "m.toml", "--out", "o", cwd=tmp_path, timeout=TIMEOUT)
    assert_refused(res, "vehicle[5].video", f"port {taken_udp_port}", "in use")
    assert tree(tmp_path) == before


def test_gcs_two_vehicles_on_one_video_port_are_refused(warm, tmp_path):
    pytest.importorskip("cv2")
    p = free_udp_port()
    (tmp_path / "m.toml").write_text(_camera_mission(free_udp_port(), [p + 1, p, 9, 10, 11, p]))
    res = warm("gcs", "m.toml", "--out", "o", cwd=tmp_path, timeout=TIMEOUT)
    assert_refused(res, "vehicle[5].video", "vehicle[1]", "own port")


def test_gcs_video_above_its_link_rate_is_refused(warm, tmp_path):
    pytest.importorskip("cv2")
    ports = [free_udp_port() for _ in range(6)]
    text = _camera_mission(free_udp_port(), ports, video_link_rate=100000.0)
    (tmp_path / "m.toml").write_text(text)
    res = warm("gcs", "m.toml", "--out", "o", cwd=tmp_path, timeout=TIMEOUT)
    assert_refused(res, "video 127.0.0.1", "587760 B/s", "station.video_link_rate")


def test_gcs_camera_without_the_vision_extra_names_the_extra(tmp_path):
    """OpenCV hidden from the interpreter (``sys.modules["cv2"] = None``)."""
    code = ("import sys; sys.modules['cv2'] = None; from flocking.cli import main; "
            "sys.exit(main(sys.argv[1:]))")  # fmt: skip
    ports = [free_udp_port() for _ in range(6)]
    (tmp_path / "m.toml").write_text(_camera_mission(free_udp_port(), ports))
    res = subprocess.run([sys.executable, "-c", code, "gcs", "m.toml", "--out", "o"],
                         capture_output=True, text=True, cwd=tmp_path, env=env(),
                         timeout=120)  # fmt: skip
    line = assert_refused(res, "perception.camera", "vision")
    assert "flocking[vision]" in line
    assert not (tmp_path / "o").exists()
