"""Every example in README.md and docs/ runs, and every link resolves.

- each ```python block is executed (a block whose first line is a comment starting with
  ``# not run`` is skipped: the marker is visible where the block is shown, and says why);
- each ``flocking ...`` line of a shell block is parsed by the real parser (its subcommand and
  options exist, its choices are valid), and the quick ones (``--help``, ``--list``,
  ``--version``, ``scenarios``) are run;
- every relative link of README.md and CHANGELOG.md points to a file that exists (the site's
  own links are checked by Sphinx, ``-W`` in ``make test``).
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

from flocking.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted(
    [ROOT / "README.md"]
    + [
        p
        for p in (ROOT / "docs").rglob("*.md")
        if not {"_build", "generated"} & set(p.relative_to(ROOT / "docs").parts)
    ]
)
FENCE = re.compile(
    r"^(?P<indent>[ \t]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```", re.M | re.S
)
NOT_RUN = "# not run"


def _blocks(kinds: tuple[str, ...]) -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in FENCE.finditer(text):
            if m["info"].strip() in kinds:
                line = text[: m.start()].count("\n") + 1
                body = textwrap.dedent(
                    "\n".join(x[len(m["indent"]) :] for x in m["body"].split("\n"))
                )
                out.append((f"{page.relative_to(ROOT)}:{line}", body))
    return out


PYTHON = _blocks(("python",))
SHELL = _blocks(("sh", "", "console", "bash"))


def test_the_pages_have_examples():
    assert len(PYTHON) >= 5
    assert sum("flocking " in body for _, body in SHELL) >= 10


@pytest.mark.parametrize(("where", "code"), PYTHON, ids=[w for w, _ in PYTHON])
def test_python_example_runs(where, code, tmp_path, monkeypatch):
    if code.lstrip().startswith(NOT_RUN):
        pytest.skip(code.lstrip().splitlines()[0])
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    module = types.ModuleType("flocking_docs_example")  # dataclasses look their module up
    monkeypatch.setitem(sys.modules, module.__name__, module)
    exec(compile(code, where, "exec", dont_inherit=True), module.__dict__)


def _command_lines() -> list[tuple[str, list[str]]]:
    out = []
    for where, body in SHELL:
        body = body.replace("\\\n", " ")
        lines = [line.strip() for line in body.splitlines()]
        # a console block with prompts: the lines without one are the commands' output
        prompted = any(line.startswith("$ ") for line in lines)
        for line in lines:
            if line.startswith("$ "):
                line = line[2:]
            elif prompted:
                continue
            if not line.startswith("flocking ") or "[-" in line:
                continue  # not a command, or a synopsis ("[--sigma S]") rather than an example
            line = line.removesuffix("&").rstrip()  # started in the background
            words = shlex.split(line, comments=True)
            out.append((where, words[1:]))
    return out


COMMANDS = _command_lines()


@pytest.mark.parametrize(("where", "argv"), COMMANDS, ids=[" ".join(a) for _, a in COMMANDS])
def test_shell_example_parses(where, argv):
    parser = build_parser()
    try:
        parser.parse_args(argv)
    except SystemExit as exc:  # argparse refuses: an option or a choice the code does not have
        pytest.fail(f"{where}: flocking {' '.join(argv)}: refused by the parser ({exc.code})")


QUICK = [
    ["--version"],
    ["--help"],
    ["scenarios"],
    ["scenarios", "paper"],
    ["formation", "--list"],
    ["gcs", "--list"],
    *[[cmd, "--help"] for cmd in ("run", "compare", "sweep", "formation", "sitl", "gcs")],
]


@pytest.mark.parametrize("argv", QUICK, ids=[" ".join(a) for a in QUICK])
def test_quick_commands_run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # --help and --version exit through argparse
        code = exc.code
    assert code == 0
    assert capsys.readouterr().out.strip()


def test_a_tiny_run_from_the_command_line(tmp_path):
    """The tour's first command, shortened: the console script end to end."""
    out = tmp_path / "paper"
    done = subprocess.run(
        [sys.executable, "-m", "flocking.cli", "run", "paper", "--set", "agents.count=8",
         "--set", "simulation.duration=1", "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert (out / "metrics.json").is_file() and (out / "complete.json").is_file()


LINK = re.compile(r"\]\((?P<target>[^)\s]+)\)")


@pytest.mark.parametrize("page", ["README.md", "CHANGELOG.md"])
def test_relative_links_resolve(page):
    text = (ROOT / page).read_text()
    targets = [m["target"] for m in LINK.finditer(text)]
    assert targets, f"{page} has no links to check"
    missing = []
    for target in targets:
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (ROOT / page).parent / target.split("#", 1)[0]
        if not path.exists():
            missing.append(target)
    assert not missing, f"{page}: links to missing files: {missing}"
