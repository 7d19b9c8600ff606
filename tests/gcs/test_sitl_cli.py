"""`flocking sitl` as a user runs it: vehicles appear on the station's port(s), then stop."""

from __future__ import annotations

import argparse
import threading

import pytest
from mavtest import PlainStation, free_udp_port

from flocking.gcs import sitl_cli


def parse(argv):
    parser = argparse.ArgumentParser(prog="flocking")
    sitl_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["sitl", *argv])


def run_in_thread(args):
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", args.func(args)), daemon=True)
    t.start()
    return t, result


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
            "2",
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


def test_sitl_rejects_a_bad_param():
    args = parse(["--param", "FS_GCS_ENABLE", "--duration", "0"])
    with pytest.raises(SystemExit):
        args.func(args)


def test_sitl_refuses_vehicles_sharing_a_listening_port(capsys):
    args = parse(
        [
            "--count",
            "2",
            "--connect",
            f"udpin:127.0.0.1:{free_udp_port()}",
            "--duration",
            "0",
            "--plant",
            "point",
        ]
    )
    assert args.func(args) == 2
    assert "--port-each" in capsys.readouterr().err


def test_sitl_reports_an_unknown_parameter(capsys):
    args = parse(["--param", "NO_SUCH_PARAM=1", "--duration", "0", "--plant", "point"])
    assert args.func(args) == 2
    assert "NO_SUCH_PARAM" in capsys.readouterr().err
