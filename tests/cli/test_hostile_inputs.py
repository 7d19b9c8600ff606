"""Every subcommand under abuse (issue 13): one line, exit code 2, no traceback, nothing written.

The generic cases are built from the registered subcommands (``flocking.cli.subcommands()``), so
a new subcommand (formation, gcs, sitl, ...) is checked for ``--help`` and unknown flags without
editing this file, and for bad paths as soon as it is listed in ``VALID`` with arguments it
accepts.
"""

from __future__ import annotations

import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cli_helpers import TINY
from flocking.cli import subcommands
from hostile_helpers import WarmCLI, assert_refused, cli, tree

COMMANDS = subcommands()

#: Arguments each subcommand accepts (paths relative to the workspace), to which one bad
#: argument at a time is added. ``{run}`` is a finished run folder.
VALID = {
    "run": ["tiny.toml", "--out", "o", "--quiet", "--no-plot"],
    "scenarios": ["tiny.toml"],
    "animate": ["run0", "--out", "o.gif"],
    "compare": ["tiny.toml", "--seeds", "1", "--out", "o", "--quiet", "--workers", "1"],
    "sweep": ["sweep.toml", "--out", "o", "--quiet", "--workers", "1"],
    "demo": ["--out", "o", "--quiet"],
    "localize": ["--trials", "5", "--no-map", "--out", "o", "--quiet"],
    "formation": ["formation-same-height", "--out", "o", "--no-plot"],
    "view": ["run0"],  # (only with a bad argument added: a good one serves until Ctrl-C)
}
#: Positional arguments that name an input path, per subcommand (index in VALID).
PATH_ARG = {"run": 0, "scenarios": 0, "animate": 0, "compare": 0, "sweep": 0, "formation": 0}


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    runner = WarmCLI(tmp_path_factory.mktemp("warm-io"))
    yield runner
    runner.close()


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """Inputs good and bad, and one finished run folder, built once."""
    root = tmp_path_factory.mktemp("hostile")
    (root / "tiny.toml").write_text(TINY.replace("duration = 15.0", "duration = 2.0"))
    (root / "bin.toml").write_bytes(b"\xff\xfe\x00x = 1\n")
    (root / "adir").mkdir()
    (root / "afile").write_text("x")
    (root / "sweep.toml").write_text('scenarios = ["tiny.toml"]\nseeds = 1\n')
    res = cli("run", "tiny.toml", "--out", "run0", "--quiet", "--no-plot", cwd=root)
    assert res.returncode == 0, res.stderr
    shutil.copytree(root / "run0", root / "run_trunc")
    npz = root / "run_trunc" / "trajectory.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    shutil.copytree(root / "run0", root / "run_partial")
    (root / "run_partial" / "complete.json").unlink()
    return root


def _refused(warm, workspace, args, *needles):
    before = tree(workspace)
    res = warm(*args, cwd=workspace)
    line = assert_refused(res, *needles)
    assert tree(workspace) == before, "a refused command left something behind"
    return line


@pytest.mark.parametrize("name", COMMANDS)
def test_help_works(workspace, name):
    res = cli(name, "--help", cwd=workspace)  # a cold start, as a user types it
    assert res.returncode == 0 and "usage: flocking" in res.stdout, res.stderr


@pytest.mark.parametrize("name", COMMANDS)
def test_unknown_flag_is_one_line(warm, workspace, name):
    _refused(warm, workspace, [name, *VALID.get(name, []), "--no-such-flag"], "unrecognized")


def _has_out(name):
    from flocking.cli import build_parser

    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices)
    return any("--out" in act.option_strings for act in sub.choices[name]._actions)


@pytest.mark.parametrize("name", [c for c in COMMANDS if _has_out(c)])
@pytest.mark.parametrize("bad", ["", "afile", "afile/below"])
def test_bad_out_is_refused_before_any_work(warm, workspace, name, bad):
    args = [name, *VALID.get(name, ["--out", "o"])]  # a new command: at least its --out
    i = args.index("--out")
    if name == "animate" and bad == "afile":
        bad = "adir"  # animate writes a file: a folder is the bad --out
    args[i + 1] = bad
    _refused(warm, workspace, args, "--out")


@pytest.mark.parametrize("name", sorted(PATH_ARG))
@pytest.mark.parametrize("bad", ["", "adir", "bin.toml", "missing.toml"])
def test_bad_input_path(warm, workspace, name, bad):
    args = [name, *VALID[name]]
    if name == "animate" and bad in ("bin.toml",):
        bad = "afile"
    args[PATH_ARG[name] + 1] = bad
    _refused(warm, workspace, args)


def test_top_level():
    res = cli("--version", cwd=None)
    assert res.returncode == 0 and res.stdout.startswith("flocking ")
    res = cli("frobnicate", cwd=None)
    assert_refused(res, "invalid choice")
    assert_refused(cli(cwd=None), "required")


SPECIFIC = [
    # issue 13, items 1-13 (each reproduced there)
    (["run", "tiny.toml", "--set", "simulation.duration=0.001", "--out", "o"],
     ["--set simulation.duration=0.001", "shorter than one step"]),
    (["compare", "tiny.toml", "--set", "simulation.duration=0.001", "--out", "o"],
     ["shorter than one step"]),
    (["run", "tiny.toml", "--set", "agents.count=1000000000000", "--out", "o"],
     ["agents.count", "GB"]),
    (["run", "tiny.toml", "--set", "params.d=10", "--out", "o"], ["--set params.d=10", "params.r"]),
    (["run", "tiny.toml", "--set", "target.position=[60.0, 15.0]", "--out", "o"],
     ["target.position", "inside obstacles.spheres[0]"]),
    (["run", "tiny.toml", "--set", "simulation.dt=-1", "--out", "o"],
     ["--set simulation.dt=-1: simulation.dt: must be > 0"]),
    (["run", "tiny.toml", "--set", "nonsense", "--out", "o"], ["--set nonsense", "KEY=VALUE"]),
    (["run", "tiny.toml", "--seed", "-1", "--out", "o"], ["--seed: seed: must be >= 0"]),
    (["run", "tiny.toml", "--record-every", "0", "--out", "o"], ["--record-every"]),
    (["compare", "tiny.toml", "--workers", "0", "--out", "o"], ["--workers: must be >= 1"]),
    (["compare", "tiny.toml", "--workers", "-1", "--out", "o"], ["--workers"]),
    (["compare", "tiny.toml", "--algorithms", "", "--out", "o"], ["--algorithms: empty"]),
    (["compare", "tiny.toml", "--algorithms", "fmoa,fmoa", "--out", "o"], ["given twice"]),
    (["compare", "paper", "paper", "--out", "o"], ["scenarios: 'paper' given twice"]),
    (["compare", "tiny.toml", "--seeds", "0", "--out", "o"], ["--seeds: must be >= 1"]),
    (["compare", "tiny.toml", "--scheduler", "notaurl", "--out", "o"], ["--scheduler"]),
    (["compare", "tiny.toml", "--scheduler", "tcp://127.0.0.1:1", "--out", "o"],
     ["cannot reach"]),
    (["animate", "run0", "--fps", "0"], ["--fps"]),
    (["animate", "run0", "--fps", "-5"], ["--fps"]),
    (["animate", "run0", "--out", "x.avi"], ["--out x.avi", ".gif or .mp4"]),
    (["animate", "adir"], ["adir", "no scenario.toml"]),
    (["animate", "run_trunc", "--out", "t.gif"], ["trajectory.npz", "unreadable"]),
    (["demo", "--seeds", "0", "--out", "o"], ["--seeds"]),
    (["localize", "--drop-prob", "1", "--out", "o"], ["--drop-prob"]),
    (["scenarios", "no-such"], ["neither a file nor a built-in"]),
    # issue 22: the page
    (["view", "adir"], ["RUN_DIR", "no scenario.toml"]),
    (["view", "missing"], ["RUN_DIR", "no such folder"]),
    (["view", "run0", "run_partial"], ["run_partial", "incomplete (no complete.json)"]),
    (["view", "run0", "--token", "short"], ["--token", "at least 16"]),
    (["view", "run0", "--host", "0.0.0.0"], ["--host", "not loopback"]),
    (["view", "run0", "--port", "70000"], ["--port", "0 to 65535"]),
    (["gcs", "six-sitl", "--out", "o", "--ui", "--ui-host", "0.0.0.0"], ["--ui-host"]),
    (["gcs", "six-sitl", "--out", "o", "--ui", "--ui-token", "x" * 15], ["--ui-token"]),
    # issue 24: global guidance that cannot plan
    (["run", "tiny.toml", "--set", 'guidance.global="carrot"', "--set",
      "target.position=[62.0, 22.0]", "--out", "o"], ["target.position", "no free cell"]),
    (["run", "tiny.toml", "--set", 'guidance.global="per-agent"', "--set",
      "guidance.resolution=0.0001", "--out", "o"], ["guidance.resolution", "GB"]),
    (["run", "tiny.toml", "--set", 'guidance.global="carrot"', "--set",
      "guidance.resolution=0", "--out", "o"], ["guidance.resolution: must be > 0"]),
    (["run", "tiny.toml", "--set", 'guidance.global="far"', "--out", "o"],
     ["guidance.global: must be one of off, carrot, per-agent"]),
    (["compare", "tiny.toml", "--set", 'guidance.global="carrot"', "--set",
      "target.position=[62.0, 22.0]", "--out", "o"], ["no free cell"]),
    # issue 24: a formation's global guidance that cannot plan
    (["formation", "formation-wall", "--set", 'guidance.global="per-agent"', "--set",
      "guidance.resolution=0", "--out", "o"], ["guidance.resolution", "> 0"]),
    (["formation", "formation-wall", "--set", 'guidance.global="per-agent"', "--set",
      "guidance.resolution=0.0005", "--out", "o"], ["guidance.resolution", "GB"]),
    (["formation", "formation-wall", "--set", 'guidance.global="per-agent"', "--set",
      "guidance.resolution=1.0", "--set",
      "obstacles.spheres=[{center = [9.5, 3.9, 2.0], radius = 0.3}]", "--out", "o"],
     ["guidance.global", "slot 0", "no free cell"]),
    (["formation", "formation-wall", "--set", 'guidance.global="carrot"', "--out", "o"],
     ["guidance.global", "off, per-agent"]),
]  # fmt: skip


@pytest.mark.parametrize("args, needles", SPECIFIC, ids=[" ".join(a) for a, _ in SPECIFIC])
def test_specific_refusals(warm, workspace, args, needles):
    _refused(warm, workspace, args, *needles)


def test_view_on_a_port_in_use(warm, workspace):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = str(busy.getsockname()[1])
        _refused(warm, workspace, ["view", "run0", "--port", port], "--port", "in use")


SWEEPS = [
    ('scenarios = ["tiny.toml"]\nseeds = [0, 0]\n', "seeds: 0 given twice"),
    ('scenarios = ["tiny.toml"]\nseeds = []\n', "seeds: an empty list"),
    ('scenarios = ["tiny.toml", "tiny.toml"]\n', "given twice"),
    ('scenarios = ["tiny.toml"]\nalgorithms = ["fmoa", "fmoa"]\n', "given twice"),
    ('scenarios = ["tiny.toml"]\nseeds = 100000000000\n', "seeds: at most"),
    ('scenarios = ["tiny.toml"]\n[grid]\n"params.d" = [6.0, 6.0]\n', "given twice"),
    ('scenarios = ["tiny.toml"]\n[grid]\n"params.d" = [20.0]\n', "grid.params.d = 20.0: params.d"),
    ('scenarios = ["tiny.toml"]\nset = ["simulation.dt=0"]\n', "set[0]"),
]


@pytest.mark.parametrize("text, needle", SWEEPS)
def test_bad_sweep_files(warm, workspace, tmp_path, text, needle):
    shutil.copy(workspace / "tiny.toml", tmp_path / "tiny.toml")
    (tmp_path / "s.toml").write_text(text)
    before = tree(tmp_path)
    res = warm("sweep", "s.toml", "--out", "o", cwd=tmp_path)
    assert_refused(res, "s.toml", needle)
    assert tree(tmp_path) == before


def test_runs_jsonl_that_is_a_folder(warm, workspace, tmp_path):
    shutil.copy(workspace / "tiny.toml", tmp_path / "tiny.toml")
    (tmp_path / "o" / "runs.jsonl").mkdir(parents=True)
    res = warm("compare", "tiny.toml", "--seeds", "1", "--out", "o", cwd=tmp_path)
    assert_refused(res, "runs.jsonl")


QUIET_HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


@settings(max_examples=25, deadline=None, suppress_health_check=QUIET_HEALTH)
@given(data=st.binary(max_size=200), name=st.sampled_from(["scenarios", "sweep"]))
def test_random_bytes_as_an_input_file(warm, tmp_path_factory, data, name):
    """Random bytes through the command line: a one-line refusal, or (valid TOML) an answer."""
    folder = tmp_path_factory.mktemp("bytes")
    (folder / "x.toml").write_bytes(data)
    before = tree(folder)
    res = warm(name, "x.toml", *(["--out", "o", "--quiet"] if name == "sweep" else []),
               cwd=folder)  # fmt: skip
    if res.returncode != 0 or name == "sweep":
        assert_refused(res, "x.toml")
        assert tree(folder) == before
