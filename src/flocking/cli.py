"""Command line: a thin dispatcher over subcommands that their subsystems register.

Each module of :data:`COMMANDS` has ``add_parser(subparsers)``, which adds its subcommands with
``func(args) -> int`` as a default (and ``plots=True`` when the command draws figures, so that
the non-interactive Agg backend is chosen here, never in library code). Adding a subsystem's
commands is one line in :data:`COMMANDS`.

An ``--out`` option is checked here before the command starts, for every subcommand: as an
output folder, or as an output file when the subcommand sets ``out_kind="file"`` (``None``
skips the check).

Every refusal is one line on stderr, ``flocking: error: SOURCE: PROBLEM``, and exit code 2:
argparse's usage errors too. Interrupted: exit 130. Every run of a comparison raised: exit 1.
A resource outside the program that fails (:class:`~flocking.base.errors.Unavailable`: a port
taken, a connection refused, nothing heard): one line, exit 1. Threads never print a
traceback: what the library logs is one ``flocking: ...`` line (the traceback with
``FLOCKING_TRACEBACK=1``); a command whose own thread failed
(:class:`~flocking.base.errors.ThreadFault`, after the command landed what it flies): one line
naming the thread and the exception, exit 1.
"""

from __future__ import annotations

import _thread
import argparse
import importlib
import logging
import os
import signal
import sys
import threading

from flocking.base.errors import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    ThreadFault,
    Unavailable,
    error_line,
    one_line,
    user_errors,
)

#: Modules that register subcommands, in the order ``--help`` lists them.
COMMANDS = (
    "flocking.runs.cli",  # run, scenarios, animate
    "flocking.experiments.cli",  # compare, sweep
    "flocking.demo",  # demo
    "flocking.localization.cli",  # localize
    "flocking.formation.cli",  # formation
    "flocking.sitl.cli",  # sitl
    "flocking.gcs.cli",  # gcs
    "flocking.ui.cli",  # view (and gcs --ui, formation --ui)
)

#: The modules of :data:`COMMANDS` that each subcommand's parser needs (its own, and any that
#: add options to it). A command line naming one imports only these: the others' imports
#: (scipy, the laws, the built-in scenarios) cost about a second of CPU per process, which a
#: refusal need not pay. ``tests/cli/test_parser_subsets.py`` checks it against the full parser.
MODULES_OF = {
    "run": ("flocking.runs.cli",),
    "scenarios": ("flocking.runs.cli",),
    "animate": ("flocking.runs.cli",),
    "compare": ("flocking.experiments.cli",),
    "sweep": ("flocking.experiments.cli",),
    "demo": ("flocking.demo",),
    "localize": ("flocking.localization.cli",),
    "formation": ("flocking.formation.cli", "flocking.ui.cli"),
    "sitl": ("flocking.sitl.cli",),
    "gcs": ("flocking.gcs.cli", "flocking.ui.cli"),
    "view": ("flocking.ui.cli",),
}

TRACEBACK_ENV = "FLOCKING_TRACEBACK"


class Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print ``message`` as one ``flocking: error:`` line with the subcommand, exit 2."""
        where = self.prog.split(" ", 1)[1] + ": " if " " in self.prog else ""
        sys.stderr.write(error_line(f"{where}{message} (see {self.prog} --help)") + "\n")
        sys.exit(EXIT_USAGE)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``flocking`` parser, with the subcommands every module of :data:`COMMANDS` adds.

    Parameters
    ----------
    command : str, optional
        A subcommand of :data:`MODULES_OF`: only the modules it needs register theirs (the
        parser then knows that subcommand, and perhaps a few beside it). Otherwise, or for a
        name that is not a subcommand, all of them.
    """
    from flocking.base.version import __version__

    parser = Parser(
        prog="flocking",
        description="Multi-agent flocking with obstacle avoidance: Olfati-Saber and FMOA.",
    )
    parser.add_argument("--version", action="version", version=f"flocking {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    needed = MODULES_OF.get(command or "", COMMANDS)
    for name in COMMANDS:
        if name in needed:
            importlib.import_module(name).add_parser(sub)
    return parser


def command_of(argv: list[str]) -> str | None:
    """The subcommand an argument list names: its first word that is not an option (only
    ``--help`` and ``--version`` may come before it), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def subcommands() -> list[str]:
    """Names of every registered subcommand (the hostile-input tests iterate over them)."""
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


def _check_out(args: argparse.Namespace) -> None:
    """Refuse a bad ``--out`` before any subcommand spends its work (see the module doc)."""
    from flocking.base.outdir import check_out_dir, check_out_file

    out = getattr(args, "out", None)
    kind = getattr(args, "out_kind", "dir")
    if out is None or kind is None:
        return
    if kind == "file":
        check_out_file(out)
    else:
        check_out_dir(out)


class _OneLine(logging.Formatter):
    """Log records as one ``flocking: LEVEL: ...`` line, the exception's type and message
    instead of its traceback (unless ``FLOCKING_TRACEBACK`` is set)."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            if os.environ.get(TRACEBACK_ENV):
                return f"flocking: {record.levelname.lower()}: {text}\n" + self.formatException(
                    record.exc_info
                )
            text = f"{text}: {type(exc).__name__}: {exc}"
        return f"flocking: {record.levelname.lower()}: {one_line(text)}"


class _Stderr(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is at the time of the record."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):  # type: ignore[override]
        """``sys.stderr`` now."""
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def _quiet_threads() -> None:
    """Make what the library logs (warnings and errors, e.g. a thread that stopped on an
    exception) one line each, and a thread's uncaught exception one line too."""
    handler = _Stderr()
    handler.setFormatter(_OneLine())
    handler.setLevel(logging.WARNING)
    logger = logging.getLogger("flocking")
    if not any(isinstance(h.formatter, _OneLine) for h in logger.handlers):
        # a handler found: logging's last resort (which prints tracebacks) is not used; the
        # records still propagate to handlers an application or a test put on the root
        logger.addHandler(handler)

    def hook(args: threading.ExceptHookArgs) -> None:
        if args.exc_type is SystemExit:
            return
        name = args.thread.name if args.thread is not None else "a thread"
        if os.environ.get(TRACEBACK_ENV):
            threading.__excepthook__(args)
            return
        print(
            error_line(f"{name} stopped: {args.exc_type.__name__}: {args.exc_value}"),
            file=sys.stderr,
            flush=True,
        )

    threading.excepthook = hook


def _use_agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


#: a Ctrl-C swallowed in a C callback and not yet delivered to the main thread
_OWED = [False]
#: a SIGINT has reached this process: an exception raised after it is the interrupt's
#: (matplotlib's C converters replace a KeyboardInterrupt raised inside them by their own
#: ValueError, "Invalid bounding box": seen when Ctrl-C landed while a figure was drawn)
_INTERRUPTED = [False]
#: (pid, thread) of this process's delivery thread
_DELIVERY: list = [None]
_DELIVERY_PERIOD = 0.05  # [s, wall] how soon a swallowed Ctrl-C reaches the main thread


def install_interrupt_delivery() -> None:
    """Install :func:`_interrupt_from_a_callback` as ``sys.unraisablehook``, with the thread
    that delivers what it records (one per process, started here: never from the hook)."""
    if _DELIVERY[0] is None:  # the first time: a forked child (a worker) gets its own too
        os.register_at_fork(after_in_child=_delivery_in_child)
    _start_delivery()
    sys.unraisablehook = _interrupt_from_a_callback
    _INTERRUPTED[0] = False
    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ):
        signal.signal(signal.SIGINT, _on_sigint)


def _on_sigint(signum, frame) -> None:
    """Python's own SIGINT handler, which also records that the interrupt came."""
    _INTERRUPTED[0] = True
    raise KeyboardInterrupt


def _start_delivery() -> None:
    if _DELIVERY[0] is None or _DELIVERY[0][0] != os.getpid():
        _OWED[0] = False
        t = threading.Thread(target=_deliver_owed, daemon=True, name="flocking interrupt delivery")
        t.start()
        _DELIVERY[0] = (os.getpid(), t)


def _delivery_in_child() -> None:
    if sys.unraisablehook is _interrupt_from_a_callback:
        _start_delivery()


def _deliver_owed() -> None:
    import time

    while True:
        time.sleep(_DELIVERY_PERIOD)
        if _OWED[0]:
            _OWED[0] = False
            _thread.interrupt_main()


def _interrupt_from_a_callback(unraisable) -> None:
    """``sys.unraisablehook``: a Ctrl-C that lands in a C callback (numba compiling a kernel)
    is swallowed there with a traceback; deliver it to the main thread instead, quietly.

    The hook only records it: the delivery thread of :func:`install_interrupt_delivery` raises
    it in the main thread a moment later. A KeyboardInterrupt raised inside the hook would
    itself be swallowed by the interpreter (with a traceback), and a hook that started a thread
    of its own was seen to be interrupted there, by the delivery before, on a loaded machine.
    """
    try:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            _OWED[0] = True
            return
    except KeyboardInterrupt:  # an earlier delivery landed here, inside the hook: again
        _OWED[0] = True
        return
    sys.__unraisablehook__(unraisable)


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``).

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    int
        The exit code: 0, 1 (a run failed, or an unexpected error), 2 (bad input), 130
        (interrupted).
    """
    install_interrupt_delivery()
    if argv is None:
        argv = sys.argv[1:]
    try:
        parser = build_parser(command_of(argv))
    except KeyboardInterrupt:  # Ctrl-C while the subcommands are still being imported
        print("flocking: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    args = parser.parse_args(argv)
    _quiet_threads()
    try:
        _check_out(args)
        if getattr(args, "plots", False):
            _use_agg()
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("flocking: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        os._exit(0)
    except Unavailable as exc:
        print(error_line(exc), file=sys.stderr)
        return EXIT_FAILED
    except ThreadFault as exc:  # one of the command's threads failed; the command acted on it
        if os.environ.get(TRACEBACK_ENV):
            import traceback

            traceback.print_exception(exc.error, file=sys.stderr)
        print(error_line(exc), file=sys.stderr)
        return EXIT_FAILED
    except MemoryError:
        print(error_line("out of memory; lower agents.count or --workers"), file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:
        if _INTERRUPTED[0]:  # the interrupt, masked by a library's own error
            print("flocking: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        if isinstance(exc, user_errors()):
            print(error_line(exc), file=sys.stderr)
            return EXIT_USAGE
        return _unexpected(exc)


def _unexpected(exc: Exception) -> int:
    """Anything else: one line too (the traceback with FLOCKING_TRACEBACK=1), exit code 1."""
    if isinstance(exc, OSError):  # disk full, permissions changed under us, ...
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(error_line(f"{where}{exc.strerror or exc}"), file=sys.stderr)
        return EXIT_FAILED
    if os.environ.get(TRACEBACK_ENV):
        raise exc
    print(
        error_line(
            f"internal error: {type(exc).__name__}: {one_line(exc)} (rerun with "
            f"{TRACEBACK_ENV}=1 for the traceback, and please report it)"
        ),
        file=sys.stderr,
    )
    return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
