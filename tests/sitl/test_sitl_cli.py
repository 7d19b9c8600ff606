"""`flocking sitl` as a user runs it: vehicles appear on the station's port(s), then stop.

The command builds its fleet on the wall clock unless given a clock (its station is another
process), so the two tests that fly it with a station are ``realtime``: their margins are wall
seconds at x5 (``--duration`` 10 and 7.5 mission s, that is 2 and 1.5 s wall; 10 s wall to
hear the vehicles; 3 and 5 s for one parameter round trip), each several times what an idle
machine needs, and the rate check counts simulated timestamps, which the load does not move.
The plain station runs on a wall clock at the same x5. ``--duration`` itself is tested on a
lockstep clock."""

from __future__ import annotations

import argparse
import threading

import pytest

from flocking.sitl import cli as sitl_cli
from mavtest import PlainStation, free_udp_port


def parse(argv):
    parser = argparse.ArgumentParser(prog="flocking")
    sitl_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["sitl", *argv])


def refused(capsys, argv) -> str:
    """``flocking sitl ARGV`` through the command line's one error path: exit code 2, before
    anything starts; returns the one line on stderr."""
    from flocking.cli import main

    try:
        code = main(["sitl", *argv])
    except SystemExit as exc:  # argparse's refusals exit from the parser
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("flocking: error:"), err
    return err


def run_in_thread(args):
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", args.func(args)), daemon=True)
    t.start()
    return t, result


@pytest.mark.realtime
@pytest.mark.parametrize("port_each", [False, True])
def test_sitl_vehicles_reach_the_station(port_each, capsys):
    count = 3
    base = free_udp_port()
    ports = [base + i for i in range(count)] if port_each else [base]  # --port-each counts up
    st = PlainStation([f"udpin:127.0.0.1:{p}" for p in ports], scale=5.0)
    try:
        argv = [
            "--count",
            str(count),
            "--connect",
            f"udpout:127.0.0.1:{ports[0]}",
            "--sysid",
            "11",
            "--time-scale",
            "5",
            "--duration",
            "10",  # mission seconds: 2 s wall at x5
            "--plant",
            "point",
            "--param",
            "FS_GCS_ENABLE=5",
            "--status-every",
            "1",
        ]
        if port_each:
            argv.append("--port-each")
        args = parse(argv)
        t, result = run_in_thread(args)
        st.wait_vehicles([11, 12, 13], seconds=10)
        if port_each:  # each vehicle on its own port
            assert {st.route[s] for s in (11, 12, 13)} == set(st.conns)
        st.mav(12).param_request_read_send(12, 1, b"FS_GCS_ENABLE", -1)
        st.pump(3, lambda: (12, "PARAM_VALUE") in st.latest, "PARAM_VALUE")
        assert st.latest[(12, "PARAM_VALUE")].param_value == 5
        t.join(10)
        assert not t.is_alive() and result["rc"] == 0
    finally:
        st.close()
    out = capsys.readouterr().out
    assert "3 simulated ArduCopter(s), sysid 11..13" in out
    assert "sysid  12  STABILIZE" in out


def test_sitl_duration_is_mission_seconds_on_its_clock(capsys):
    """``--duration`` counts mission seconds on the fleet's clock: on a lockstep clock (nominal
    x5) the command stops when mission time reaches 3 s, however long that takes on the wall;
    the status lines come every ``from_wall(--status-every)`` = 1 s of it. Counted in wall
    seconds, mission time would run on unchecked (lockstep time moves as fast as the fleet can
    step) and stop far past 3 s."""
    import re

    from flocking.base.clock import LockstepClock

    clock = LockstepClock(time_scale=5.0)
    argv = ["--count", "2", "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "--time-scale",
            "5", "--duration", "3", "--status-every", "0.2", "--plant", "point"]  # fmt: skip
    assert sitl_cli.run(parse(argv), clock=clock) == 0
    assert clock.now() == pytest.approx(3.0, abs=0.05)
    out = capsys.readouterr().out
    stamps = [float(t) for t in re.findall(r"^t = +([0-9.]+) s \(simulated\)$", out, re.M)]
    assert stamps == pytest.approx([0.0, 1.0, 2.0], abs=0.03)
    (stopped,) = re.findall(r"stopped at t = ([0-9.]+) s simulated", out)
    assert float(stopped) == pytest.approx(3.0, abs=0.05)


def test_sitl_rejects_a_bad_param(capsys):
    assert "NAME=VALUE" in refused(capsys, ["--param", "FS_GCS_ENABLE", "--duration", "0.1"])


def test_sitl_refuses_vehicles_sharing_a_listening_port(capsys):
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    argv = ["--count", "2", "--connect", url, "--duration", "0.1", "--plant", "point"]
    assert "--port-each" in refused(capsys, argv)


def test_sitl_reports_an_unknown_parameter(capsys):
    argv = ["--param", "NO_SUCH_PARAM=1", "--duration", "0.1", "--plant", "point"]
    assert "NO_SUCH_PARAM" in refused(capsys, argv)


@pytest.mark.realtime
def test_sitl_wsn_sends_every_vehicles_ranges(capsys):
    """--wsn box: each vehicle relays its 8 nodes' ranges (DEBUG_FLOAT_ARRAY "WSN") at
    --wsn-rate, booted with VISO_TYPE 1; --grid-at puts the first vehicle there, so the ranges
    are its distances."""
    import numpy as np

    from flocking.localization import builtin_layout
    from flocking.mavlink.wsn_ranges import ranges_of

    port = free_udp_port()
    st = PlainStation([f"udpin:127.0.0.1:{port}"], scale=5.0)
    argv = ["--count", "2", "--connect", f"udpout:127.0.0.1:{port}", "--time-scale", "5",
            "--duration", "7.5", "--plant", "point", "--status-every", "0", "--wsn", "box",
            "--wsn-sigma", "0.001", "--wsn-rate", "20", "--grid-at", "3,2"]  # fmt: skip
    try:
        t, result = run_in_thread(parse(argv))
        st.wait_vehicles([1, 2])
        for s in (1, 2):  # booted for the station's fixes: VISO_TYPE is read at boot only
            st.mav(s).param_request_read_send(s, 1, b"VISO_TYPE", -1)
        st.pump(5, lambda: all((s, "PARAM_VALUE") in st.latest for s in (1, 2)), "VISO_TYPE")
        assert [st.latest[(s, "PARAM_VALUE")].param_value for s in (1, 2)] == [1.0, 1.0]
        st.pump(10, lambda: not t.is_alive(), "the end of flocking sitl")
        assert not t.is_alive() and result["rc"] == 0
    finally:
        st.close()
    r = ranges_of(st.latest[(1, "DEBUG_FLOAT_ARRAY")])
    want = np.linalg.norm(builtin_layout("box").anchors - [3.0, 2.0, 0.0], axis=1)
    np.testing.assert_allclose(r, want, atol=0.01)
    stamps = [m.time_usec for m in st.history if m.get_type() == "DEBUG_FLOAT_ARRAY"]
    per_vehicle = len(stamps) / 2 / (max(stamps) - min(stamps)) * 1e6
    assert 18.0 < per_vehicle < 22.0  # [Hz] simulated
    assert "WSN box (8 nodes, sigma 0.001 m, 20 Hz)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("flag", "value", "words"),
    [("--wsn", "floor-2d", "2D"), ("--wsn", "no-such", "unknown layout"),
     ("--wsn-rate", "0", "--wsn-rate"), ("--grid-at", "1", "--grid-at")],
)  # fmt: skip
def test_sitl_refuses_bad_wsn_options(capsys, flag, value, words):
    argv = ["--duration", "0.1", "--plant", "point", flag, value]
    if flag != "--wsn":
        argv += ["--wsn", "box"]
    assert words in refused(capsys, argv)
