"""A command line that names a subcommand builds only the parsers that subcommand needs
(``flocking.cli.MODULES_OF``): the subcommand must come out the same as in the full parser."""

from __future__ import annotations

import argparse

import pytest

from flocking.cli import MODULES_OF, build_parser, command_of


def _commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _shape(p: argparse.ArgumentParser) -> list[tuple]:
    """What a user can type and what it sets: every action's flags, dest, default, choices."""
    return sorted(
        (tuple(a.option_strings), a.dest, repr(a.default), repr(a.choices), a.nargs)
        for a in p._actions
    ) + sorted((k, repr(v)) for k, v in p._defaults.items() if k != "func")


def test_every_subcommand_says_which_modules_it_needs():
    assert set(_commands(build_parser())) == set(MODULES_OF)


@pytest.mark.parametrize("command", sorted(MODULES_OF))
def test_a_subcommand_alone_is_the_subcommand_of_the_full_parser(command):
    alone = _commands(build_parser(command))
    assert command in alone
    assert _shape(alone[command]) == _shape(_commands(build_parser())[command])
    # the command it runs is the same function (a wrapper such as gcs --ui's is rebuilt)
    func = alone[command]._defaults["func"]
    full = _commands(build_parser())[command]._defaults["func"]
    assert getattr(func, "__qualname__", None) == getattr(full, "__qualname__", None)


@pytest.mark.parametrize(
    ("argv", "command"),
    [
        (["sitl", "--count", "2"], "sitl"),
        (["--help"], None),
        (["--version"], None),
        ([], None),
        (["run", "paper", "--out", "x"], "run"),
        (["no-such", "run"], "no-such"),
    ],
)
def test_the_command_is_the_first_word_that_is_not_an_option(argv, command):
    assert command_of(argv) == command


def test_an_unknown_subcommand_lists_every_one(capsys):
    with pytest.raises(SystemExit) as exit_:
        build_parser(command_of(["no-such"])).parse_args(["no-such"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    for name in MODULES_OF:
        assert repr(name) in err
