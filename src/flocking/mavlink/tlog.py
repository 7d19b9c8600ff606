"""A .tlog of every MAVLink message in and out, in pymavlink's format (what MAVProxy writes
and ``mavutil.mavlink_connection(path)`` reads): per message an 8-byte big-endian timestamp
[us since the Unix epoch] followed by the message's bytes as they went over the link.

SETUP_SIGNING carries the fleet's secret, so it is logged with its key and timestamp zeroed
(re-packed with the same ids and sequence number): the log keeps the event, not the key.
"""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path

from flocking.mavlink import mav
from flocking.mavlink.mav import mavlink


def _redacted(msg) -> bytes:
    if msg.get_type() != "SETUP_SIGNING":
        return bytes(msg.get_msgbuf())
    codec = mav.new_codec(msg.get_srcSystem(), msg.get_srcComponent())
    codec.seq = msg.get_seq()
    blank = mavlink.MAVLink_setup_signing_message(
        msg.target_system, msg.target_component, [0] * 32, 0
    )
    return bytes(blank.pack(codec))


class TlogWriter:
    """Append MAVLink messages to a .tlog (thread-safe; links in several threads may share it).

    Parameters
    ----------
    path : str or Path or None
        The file; None keeps the messages in memory (at most :data:`MEMORY_LIMIT` bytes, the
        rest counted in ``dropped``) until :meth:`open` names the file, so that nothing is
        written before a station's checks pass.
    clock : callable -> float, [s]
        Wall-clock seconds for the timestamps (``time.time``).
    """

    MEMORY_LIMIT = 64 * 2**20  # [bytes] held before the file is opened

    def __init__(self, path: str | Path | None, clock=time.time):
        self.path = None if path is None else Path(path)
        self._file = None
        self._held: list[bytes] = []
        self._held_bytes = 0
        self._closed = False
        self._lock = threading.Lock()
        self._clock = clock
        self.count = 0
        self.dropped = 0
        if self.path is not None:
            self.open(self.path)

    def open(self, path: str | Path) -> None:
        """Write what was held in memory to ``path`` and append to it from now on."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with self._lock:
            self.path = path
            self._file = open(path, "wb")  # noqa: SIM115 (closed by close())
            self._file.write(b"".join(self._held))
            self._held.clear()

    def write(self, msg) -> None:
        """Log one message (in or out) with the current time."""
        buf = _redacted(msg)
        with self._lock:  # stamp inside the lock: links in several threads stay in order
            if self._closed:
                return
            record = struct.pack(">Q", int(self._clock() * 1e6)) + buf
            if self._file is not None:
                self._file.write(record)
            elif self._held_bytes + len(record) <= self.MEMORY_LIMIT:
                self._held.append(record)
                self._held_bytes += len(record)
            else:
                self.dropped += 1
                return
            self.count += 1

    def close(self) -> None:
        """Close the file (what was held in memory and never written is dropped); later
        writes are dropped."""
        with self._lock:
            self._closed = True
            self._held.clear()
            if self._file is not None:
                self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
