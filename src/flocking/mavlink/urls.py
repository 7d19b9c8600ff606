"""MAVLink connection URLs as pymavlink spells them: checked before anything opens, and the
failures of opening them as one line each.

:func:`parse_url` refuses a malformed URL (a user error, exit 2): an unknown kind, a missing
host or port, a port outside 1..65535. :func:`open_failure` turns what the operating system
says when the connection is opened (a port in use, a connection refused, an unknown host, no
answer within :data:`CONNECT_TIMEOUT`) into an :class:`~flocking.base.errors.Unavailable`
naming the URL and what to check (exit 1).
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass

from flocking.base.errors import Unavailable, UsageError

#: network kinds, as pymavlink spells them
NET_KINDS = ("udpin", "udpout", "udp", "tcp", "tcpin")
SERIAL_PREFIXES = ("/dev/", "com")
PORT_MIN, PORT_MAX = 1, 65535
#: [s] wall: longest wait for a TCP connection or a host name (then: exit 1)
CONNECT_TIMEOUT = 5.0
SPELLING = "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device"


@dataclass(frozen=True)
class MavUrl:
    """A parsed network URL.

    Attributes
    ----------
    kind : {"udpin", "udpout", "udp", "tcp", "tcpin"}
    host : str
    port : int
        In 1..65535.
    """

    kind: str
    host: str
    port: int

    @property
    def listens(self) -> bool:
        """Whether this end binds the port (udpin, udp, tcpin) rather than connecting out."""
        return self.kind in ("udpin", "udp", "tcpin")

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_url(url: object, source: str) -> MavUrl | None:
    """The network URL ``url`` parsed (None for a serial device), or a one-line refusal.

    Parameters
    ----------
    url : object
        The text given.
    source : str
        Names it in errors (``--connect``, ``mission.toml: vehicle[0].url``).

    Raises
    ------
    UsageError
    """
    if not isinstance(url, str) or not url.strip():
        raise UsageError(source, f"empty; give {SPELLING}")
    if url.lower().startswith(SERIAL_PREFIXES):
        return None
    kind, sep, rest = url.partition(":")
    if not sep or kind.lower() not in NET_KINDS:
        raise UsageError(source, f"{url!r} is not a pymavlink URL ({SPELLING})")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or ":" in host:
        raise UsageError(source, f"{url!r}: give {kind}:HOST:PORT (e.g. {kind}:127.0.0.1:14550)")
    try:
        port = int(port_text, 10)
    except ValueError:
        raise UsageError(
            source, f"{url!r}: the port must be an integer in {PORT_MIN}..{PORT_MAX}"
        ) from None
    if not PORT_MIN <= port <= PORT_MAX:
        raise UsageError(source, f"{url!r}: the port must be in {PORT_MIN}..{PORT_MAX}, got {port}")
    return MavUrl(kind.lower(), host, port)


def resolve(url: MavUrl) -> None:
    """Look the host up (an unknown host: :class:`Unavailable`, naming the URL)."""
    try:
        socket.getaddrinfo(url.host, url.port, socket.AF_INET)
    except (socket.gaierror, UnicodeError) as exc:
        raise Unavailable(
            f"{url}: unknown host {url.host!r} ({getattr(exc, 'strerror', None) or exc}); "
            "check the host name or give an IP address"
        ) from None


def open_failure(url: str, exc: BaseException) -> Unavailable:
    """What opening ``url`` raised, as one line naming the URL and what to check."""
    err = getattr(exc, "errno", None)
    if isinstance(exc, socket.gaierror):
        why = "unknown host; check the host name or give an IP address"
    elif isinstance(exc, (TimeoutError, socket.timeout)):
        why = f"no answer within {CONNECT_TIMEOUT:g} s; check the address and that it is up"
    elif err == errno.EADDRINUSE:
        why = "the port is in use by another program; stop it or choose another port"
    elif err == errno.EADDRNOTAVAIL:
        why = "the host is not an address of this machine; listen on 0.0.0.0 or 127.0.0.1"
    elif err == errno.EACCES:
        why = "permission denied (a port below 1024, or a device you may not open)"
    elif err == errno.ECONNREFUSED:
        why = "connection refused: nothing listens there; start it first or check the URL"
    elif err in (errno.ENETUNREACH, errno.EHOSTUNREACH):
        why = "the network or host is unreachable; check the address"
    elif err == errno.ENOENT:
        why = "no such serial device; check the path"
    elif isinstance(exc, OSError):
        why = f"cannot open it ({exc.strerror or exc})"
    else:
        why = f"cannot open it ({type(exc).__name__}: {exc})"
    return Unavailable(f"{url}: {why}")
