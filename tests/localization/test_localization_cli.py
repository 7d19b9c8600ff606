"""``flocking localize``: outputs and bad-input handling (exit 2, one line on stderr)."""

import argparse
import csv
import subprocess
import sys

import pytest

from flocking.localization.cli import add_parser, run


def _args(argv):
    parser = argparse.ArgumentParser(prog="flocking")
    sub = parser.add_subparsers(dest="command")
    add_parser(sub)
    return parser.parse_args(["localize", *argv])


FAST = ["--trials", "15", "--map-resolution", "2", "--map-trials", "1", "--quiet"]


def test_run_writes_table_and_figures(tmp_path, capsys):
    out = tmp_path / "res"
    args = _args(
        [
            *FAST,
            "--out",
            str(out),
            "--sigma",
            "0.2",
            "--seed",
            "3",
            "--methods",
            "paper,lls,nls,nls-huber",
        ]
    )
    assert args.func is run
    assert run(args) == 0
    stdout = capsys.readouterr().out
    assert "sigma 0.2 m" in stdout and "nls-huber" in stdout
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["method"] for r in rows] == ["paper", "lls", "nls", "nls-huber"]
    assert all(int(r["trials"]) == 15 for r in rows)
    assert all(float(r["ratio"]) > 0.3 for r in rows)
    md = (out / "summary.md").read_text()
    assert "| method |" in md and "| nls |" in md
    for png in ("error_cdf.png", "error_map.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_2d_layout_without_map(tmp_path, capsys):
    out = tmp_path / "res2d"
    assert run(_args([*FAST, "--layout", "floor-2d", "--no-map", "--out", str(out)])) == 0
    assert (out / "error_cdf.png").exists() and not (out / "error_map.png").exists()
    assert "2D" in capsys.readouterr().out


def test_seed_reproducible(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        assert run(_args([*FAST, "--no-map", "--seed", "9", "--out", str(d)])) == 0
    assert (a / "summary.csv").read_text() == (b / "summary.csv").read_text()


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--sigma", "-1"], "--sigma must be > 0"),
        (["--sigma", "abc"], "--sigma must be a number"),
        (["--sigma", "nan"], "--sigma must be finite"),
        (["--trials", "0"], "--trials must be >= 1"),
        (["--trials", "1.5"], "--trials must be an integer"),
        (["--methods", "paper,magic"], "unknown method 'magic'"),
        (["--methods", ","], "no methods"),
        (["--layout", "paper_room"], "unknown layout"),
        (["--layout", "missing.toml"], "no such layout file"),
        (["--drop-prob", "2"], "--drop-prob must be <= 1"),
        (["--margin", "100"], "margin"),
        (["--map-height", "10"], "--map-height 10 is outside the room"),
        (["--seed", "-3"], "--seed must be >= 0"),
        (["--phi", "-5"], "--phi must be >= 0"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, capsys, argv, match):
    code = run(_args([*argv, "--out", str(tmp_path / "o"), "--quiet"]))
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("flocking: error: ")
    assert match in lines[0]
    assert not (tmp_path / "o" / "summary.csv").exists()


def test_bad_layout_file(tmp_path, capsys):
    p = tmp_path / "lab.toml"
    p.write_text("[[node]]\nid = 1\nposition = [0, 0, 0]\n[[node]]\nid = 1\nposition = [1, 0, 0]\n")
    assert run(_args(["--layout", str(p), "--out", str(tmp_path / "o")])) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"flocking: error: {p}: duplicate node id 1"


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert run(_args(["--out", str(f)])) == 2
    assert "not a directory" in capsys.readouterr().err


def test_subprocess_bad_input_has_no_traceback():
    code = "import sys; from flocking.localization.cli import main; sys.exit(main())"
    proc = subprocess.run(
        [sys.executable, "-c", code, "--sigma", "-1", "--quiet"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == ["flocking: error: --sigma must be > 0, got -1"]
