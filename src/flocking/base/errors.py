"""The one error path of the command line: refusals that name their source, and warnings.

Every refusal a user can cause is an exception whose message is one line,
``SOURCE: KEY: PROBLEM``, where ``SOURCE`` is what is wrong: a file, a ``--set KEY=VALUE`` or a
flag. The command line prints it as ``flocking: error: <message>`` and exits with code 2.

A failure that is not the user's input but the world's (nothing listening on a port, a port
taken by another program, an unknown host) is a :class:`Unavailable`: one line too, naming
the URL or port and what to check, and exit code 1.
"""

from __future__ import annotations

import sys

PREFIX = "flocking"
EXIT_USAGE = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class FlockingError(ValueError):
    """The base of every error a user's input can cause; the command line prints its message as
    one line, ``flocking: error: ...``, and exits with code 2."""


class UsageError(FlockingError):
    """A bad argument, file or combination of them; the message is one line naming its source."""

    def __init__(self, source: str, problem: str) -> None:
        super().__init__(f"{source}: {problem}" if source else problem)
        self.source = source
        self.problem = problem


class Unavailable(Exception):
    """A resource outside this program failed (a port taken, a connection refused, an unknown
    host, nothing heard); the command line prints its message as one line,
    ``flocking: error: ...``, and exits with code 1."""


class ThreadFault(Exception):
    """An unexpected exception in one of a run's own threads (not the user's input, not the
    world's); the command line prints its message as one line, ``flocking: error: ...``, and
    exits with code 1. See :mod:`flocking.base.faults`.

    Parameters
    ----------
    thread : str
        The thread's name.
    error : BaseException
        What it raised.
    t : float or None, [s]
        Mission time of the fault, when known.

    Attributes
    ----------
    outcome : str
        What the run did about it (set by the run: "every vehicle it still hears landed").
    """

    def __init__(self, thread: str, error: BaseException, t: float | None = None) -> None:
        super().__init__(thread, error)
        self.thread = thread
        self.error = error
        self.t = t
        self.outcome = ""

    @property
    def what(self) -> str:
        """The exception in one line: ``Type: message``."""
        text = one_line(self.error)
        return f"{type(self.error).__name__}: {text}" if text else type(self.error).__name__

    def __str__(self) -> str:
        at = f" at t = {self.t:.2f} s" if self.t is not None else ""
        tail = f"; {self.outcome}" if self.outcome else ""
        return f"{self.thread} thread failed{at}: {self.what}{tail}"

    def record(self) -> dict[str, object]:
        """The fault as JSON-able data (for a run folder)."""
        return {"thread": self.thread, "error": self.what, "t": self.t, "outcome": self.outcome}


def one_line(message: object) -> str:
    """``message`` as a single line (newlines and tabs become spaces, runs of spaces collapse)."""
    return " ".join(str(message).split())


def error_line(message: object) -> str:
    """The text the command line prints for a refusal."""
    return f"{PREFIX}: error: {one_line(message)}"


def warn(message: object) -> None:
    """One ``flocking: warning: ...`` line on stderr."""
    print(f"{PREFIX}: warning: {one_line(message)}", file=sys.stderr, flush=True)


def user_errors() -> tuple[type[BaseException], ...]:
    """The exception classes the command line reports as one line and exit code 2: every
    subclass of :class:`FlockingError`."""
    return (FlockingError,)
