"""MAVLink 2 message signing for a fleet: one 32-byte secret, set up on the vehicles with
SETUP_SIGNING as ArduPilot does, and checked strictly.

Signature (MAVLink 2): ``sha256(key + header + payload + crc + link_id + timestamp)[:6]``,
timestamp in 10 us units since 2015-01-01, strictly increasing per (link id, system,
component) stream. pymavlink's own check records a stream's timestamp *before* it verifies the
signature, so one forged packet with a far-future timestamp would lock the real station out;
:func:`enable` installs a check that verifies first. The key is never logged: :class:`SecretKey`
prints redacted, and the .tlog writer blanks SETUP_SIGNING's key.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

from flocking.mavlink.mav import mavlink

EPOCH_2015 = 1420070400  # [s] Unix time of 2015-01-01
#: messages ArduPilot accepts unsigned on a signed link (radio modems inject them)
UNSIGNED_OK = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
MAX_KEY_FILE_BYTES = 4096  # [bytes] a key is 64 hex digits; a passphrase a line
NEW_STREAM_WINDOW = 6_000_000  # [10 us] a new stream may be at most one minute behind us


@dataclass(frozen=True)
class SecretKey:
    """A fleet's 32-byte signing secret (redacted in repr and str)."""

    value: bytes = field(repr=False)

    def __post_init__(self):
        if len(self.value) != 32:
            raise ValueError("a MAVLink signing key is 32 bytes")

    def __repr__(self) -> str:
        return "SecretKey(<redacted>)"

    __str__ = __repr__

    @classmethod
    def from_passphrase(cls, passphrase: str) -> SecretKey:
        """The key MAVProxy's ``signing setup PASSPHRASE`` derives: sha256 of the passphrase."""
        return cls(hashlib.sha256(passphrase.encode()).digest())

    @classmethod
    def from_hex(cls, text: str) -> SecretKey:
        """The key written as 64 hex digits (surrounding whitespace ignored)."""
        return cls(bytes.fromhex(text.strip()))

    @classmethod
    def from_file(cls, path: str | Path, source: str | None = None) -> SecretKey:
        """Read 64 hex digits (a key) or any other text (a passphrase) from ``path``.

        Read safely (:func:`flocking.base.files.read_small_text`): a regular file of at most
        :data:`MAX_KEY_FILE_BYTES`, UTF-8, not empty. ``source`` names the file in errors.

        Raises
        ------
        UsageError
            Missing, a folder, a FIFO or device, too large, not UTF-8, or empty.
        """
        from flocking.base.errors import UsageError
        from flocking.base.files import read_small_text

        source = str(path) if source is None else source
        text = read_small_text(path, MAX_KEY_FILE_BYTES, source).strip()
        if not text:
            raise UsageError(
                source, "empty; give 64 hex digits (a key) or a passphrase (MAVProxy's hash)"
            )
        try:
            if len(text) == 64:
                return cls.from_hex(text)
        except ValueError:
            pass
        return cls.from_passphrase(text)


def timestamp_now(wall: float | None = None) -> int:
    """Signing timestamp [10 us since 2015-01-01] for Unix time ``wall`` (now if None)."""
    # the real wall clock, never the mission clock: MAVLink signing timestamps are Unix time
    # (the replay protection compares them across systems and reboots), whatever the clock
    # the mission runs on
    wall = time.time() if wall is None else wall
    return int(max(wall - EPOCH_2015, 0) * 100_000)


def _strict_check(mav, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    signing = mav.signing
    expected = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
        return False
    link_id = msgbuf[-13]
    lo, hi = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    stamp = lo + (hi << 32)
    key = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(key)
    if last is not None and stamp <= last:
        return False  # replayed or reordered
    if last is None and stamp + NEW_STREAM_WINDOW < signing.timestamp:
        return False  # a new stream from more than a minute ago
    signing.stream_timestamps[key] = stamp
    signing.timestamp = max(signing.timestamp, stamp)
    return True


def _accept_unsigned(mav, msg_id: int) -> bool:
    return msg_id in UNSIGNED_OK


def enable(conn, key: SecretKey, initial_timestamp: int | None = None, link_id: int = 0) -> None:
    """Sign everything ``conn`` sends and drop incoming messages not signed with ``key``.

    Parameters
    ----------
    conn : pymavlink mavfile
    key : SecretKey
    initial_timestamp : int or None
        Starting signing timestamp [10 us since 2015]; now when None.
    link_id : int
        This end's link id (ArduPilot uses the channel number).
    """
    conn.setup_signing(
        key.value,
        sign_outgoing=True,
        allow_unsigned_callback=_accept_unsigned,
        initial_timestamp=timestamp_now() if initial_timestamp is None else initial_timestamp,
        link_id=link_id,
    )
    conn.mav.check_signature = lambda buf, s, c: _strict_check(conn.mav, buf, s, c)


def disable(conn) -> None:
    """Stop signing on ``conn``: outgoing unsigned, and the strict signature check removed."""
    conn.disable_signing()
    conn.mav.__dict__.pop("check_signature", None)


def setup_signing_message(target_system: int, key: SecretKey, initial_timestamp: int | None = None):
    """The SETUP_SIGNING message that gives a vehicle the fleet key (send over a trusted link)."""
    stamp = timestamp_now() if initial_timestamp is None else initial_timestamp
    return mavlink.MAVLink_setup_signing_message(
        target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, list(key.value), stamp
    )


def disable_signing_message(target_system: int):
    """SETUP_SIGNING with an all-zero key and timestamp: ArduPilot's way to turn signing off."""
    return mavlink.MAVLink_setup_signing_message(
        target_system, mavlink.MAV_COMP_ID_AUTOPILOT1, [0] * 32, 0
    )
