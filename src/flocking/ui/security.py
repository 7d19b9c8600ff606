"""Who may use the page: loopback by default; another address only with a token that every
request carries; commands only as a POST from the page's own origin.

A token is accepted in the URL (``?token=``), a header (``X-Flocking-Token``) or the cookie the
page gets with its first authorised request. On a loopback address without a token, the
``Host`` header must name a loopback address too, so that a page served elsewhere cannot
rebind its own name to this port (DNS rebinding) and read or command through it.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets

from flocking.base.errors import UsageError

MIN_TOKEN_BYTES = 16
COOKIE = "flocking_token"
HEADER = "X-Flocking-Token"
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]", "::1")


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or ``localhost``) is this machine only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_access(host: str, token: str | None, host_flag: str, token_flag: str) -> str | None:
    """The token to require (None: none), after checking the flags.

    Parameters
    ----------
    host : str
        The address to bind.
    token : str or None
        As given: None, ``"random"`` (a new one is drawn) or the token itself.
    host_flag, token_flag : str
        The flags' names, for the error messages.

    Raises
    ------
    UsageError
        A non-loopback address without a token, or a token shorter than 16 bytes.
    """
    if not host.strip():
        raise UsageError(host_flag, "empty; give an address such as 127.0.0.1 or 0.0.0.0")
    if token == "random":
        return secrets.token_urlsafe(24)
    if token is not None and len(token.encode()) < MIN_TOKEN_BYTES:
        raise UsageError(
            token_flag,
            f"{len(token.encode())} bytes; must be at least {MIN_TOKEN_BYTES} (or 'random')",
        )
    if token is None and not is_loopback(host):
        raise UsageError(
            host_flag,
            f"{host} is not loopback: anyone who reaches it could command the vehicles; give "
            f"{token_flag} random (or a token of at least {MIN_TOKEN_BYTES} bytes)",
        )
    return token


def token_ok(expected: str | None, given: str | None) -> bool:
    """Whether ``given`` is ``expected`` (constant time); always True without a token."""
    if expected is None:
        return True
    return given is not None and hmac.compare_digest(expected.encode(), given.encode())


def host_ok(host_header: str | None, bound: str, port: int, token: str | None) -> bool:
    """Whether the ``Host`` header names this server (checked without a token only)."""
    if token is not None:
        return True
    if not host_header:
        return False
    name, _, p = host_header.rpartition(":")
    if not name:
        return False
    return p == str(port) and (name in LOOPBACK_NAMES or name == bound)


def origin_ok(origin: str | None, host_header: str | None) -> bool:
    """Whether ``origin`` is the page's own (``http://`` + the ``Host`` it was asked with)."""
    return bool(origin) and bool(host_header) and origin == f"http://{host_header}"
