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
    path : str or Path
    clock : callable -> float, [s]
        Wall-clock seconds for the timestamps (``time.time``).
    """

    def __init__(self, path: str | Path, clock=time.time):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self._lock = threading.Lock()
        self._clock = clock
        self.count = 0

    def write(self, msg) -> None:
        """Log one message (in or out) with the current time."""
        buf = _redacted(msg)
        with self._lock:  # stamp inside the lock: links in several threads stay in order
            if self._file.closed:
                return
            stamp = struct.pack(">Q", int(self._clock() * 1e6))
            self._file.write(stamp + buf)
            self.count += 1

    def close(self) -> None:
        """Close the file; later writes are dropped."""
        with self._lock:
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
