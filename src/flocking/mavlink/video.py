"""The video link's wire format (issue 19): each vehicle's camera frames on a UDP port of
their own, apart from the MAVLink telemetry, as the paper's video transmitter is apart from
its telemetry radio. Shared by the simulated vehicles (:mod:`flocking.sitl.video`, the
sender) and the station (:mod:`flocking.gcs.video_link`, the receiver).

A frame is an 8-bit gray image ``(H, W)``, row-major, cut into chunks of at most
:data:`CHUNK` bytes; each chunk is one UDP datagram of a :data:`HEADER` (28 bytes,
little-endian) and its bytes::

    offset  size  field
         0     2  magic b"FV"
         2     1  version (1)
         3     1  sysid: the vehicle's MAVLink system id
         4     4  frame_id: counts the vehicle's frames from 0 (uint32, wraps)
         8     4  time_boot_ms: the vehicle's time of the frame, as in its ATTITUDE and
                  LOCAL_POSITION_NED (uint32, wraps)
        12     2  width [px]
        14     2  height [px]
        16     2  hfov [0.01 deg]
        18     2  chunk: index of this chunk, 0 .. chunks - 1
        20     2  chunks: of the frame, ceil(W H / CHUNK)
        22     2  reserved (0)
        24     4  crc32 (zlib) of bytes 0..23 and the chunk's bytes

Chunk ``k`` holds the image bytes ``[k CHUNK, min((k + 1) CHUNK, W H))``. With ``CHUNK =
1400`` a datagram is at most 1428 bytes, under the 1472 bytes of UDP payload an Ethernet
MTU of 1500 carries without IP fragmentation.

Bytes on the link (UDP payloads; the 28 bytes of IPv4 and UDP headers per datagram are the
network's, not counted here, as the radio budget counts MAVLink bytes only)::

    frame_bytes = W H + 28 ceil(W H / CHUNK)
    byte_rate   = fps frame_bytes                    [B/s]

160 x 120 at 30 fps: 19 200 + 28 x 14 = 19 592 B per frame, 587 760 B/s (4.7 Mbit/s).

A receiver (:class:`FrameAssembler`) drops and counts: a datagram that is not one (too
short, another magic or version, a size that disagrees with its header, a bad CRC:
``corrupt``), one from another vehicle (``foreign``), chunks of a frame older than the
newest one completed (``late``), and frames left incomplete when a newer one completes
(``lost``: a lost datagram loses its frame). More than :data:`RESTART_AFTER` frames' worth of
late datagrams in a row mean the sender started again (frame ids from 0): they are taken
from then on.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from flocking.base.errors import UsageError

MAGIC = b"FV"
VERSION = 1
#: the header of every datagram (module docstring)
HEADER = struct.Struct("<2sBBIIHHHHHH")
CRC = struct.Struct("<I")
HEADER_BYTES = HEADER.size + CRC.size  # 28
#: image bytes per datagram
CHUNK = 1400
#: the largest datagram
MAX_DATAGRAM = HEADER_BYTES + CHUNK
#: frames being assembled at once (older incomplete ones are lost)
IN_FLIGHT = 4
#: frames' worth of datagrams in a row older than the newest frame after which the sender is
#: taken to have started again (its frame ids from 0)
RESTART_AFTER = 4


def parse_address(text: object, source: str) -> tuple[str, int]:
    """``HOST:PORT`` of a video link (where the station listens, where a vehicle sends),
    PORT in 1..65535; a one-line :class:`~flocking.base.errors.UsageError` naming ``source``
    otherwise."""
    if not isinstance(text, str) or not text.strip():
        raise UsageError(source, "empty; give HOST:PORT (e.g. 127.0.0.1:15600)")
    host, sep, port_text = text.strip().rpartition(":")
    if not sep or not host or ":" in host:
        raise UsageError(source, f"{text!r}: give HOST:PORT (e.g. 127.0.0.1:15600)")
    try:
        port = int(port_text, 10)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise UsageError(source, f"{text!r}: the port must be an integer in 1..65535")
    return host, port


def chunks_of(width: int, height: int) -> int:
    """Datagrams per frame, ``ceil(W H / CHUNK)``."""
    return max(1, math.ceil(width * height / CHUNK))


def frame_bytes(width: int, height: int) -> int:
    """Bytes of one frame on the link (UDP payloads): ``W H + 28 ceil(W H / CHUNK)``."""
    return width * height + HEADER_BYTES * chunks_of(width, height)


def byte_rate(width: int, height: int, fps: float) -> float:
    """The video link's bytes per second [B/s]: ``fps frame_bytes(W, H)``."""
    return float(fps) * frame_bytes(width, height)


def encode_frame(
    image: np.ndarray, sysid: int, frame_id: int, time_boot_ms: int, hfov_deg: float
) -> list[bytes]:
    """The datagrams of one frame (module docstring).

    Parameters
    ----------
    image : (H, W) uint8 ndarray
    sysid : int
        1..255.
    frame_id, time_boot_ms : int
        Taken modulo 2**32.
    hfov_deg : float, [deg]
    """
    img = np.ascontiguousarray(image, dtype=np.uint8)
    h, w = img.shape
    data = img.tobytes()
    n = chunks_of(w, h)
    out = []
    for k in range(n):
        body = data[k * CHUNK : (k + 1) * CHUNK]
        head = HEADER.pack(
            MAGIC, VERSION, int(sysid), int(frame_id) & 0xFFFFFFFF,
            int(time_boot_ms) & 0xFFFFFFFF, w, h, int(round(hfov_deg * 100)), k, n, 0,
        )  # fmt: skip
        out.append(head + CRC.pack(zlib.crc32(body, zlib.crc32(head))) + body)
    return out


@dataclass(frozen=True)
class VideoFrame:
    """One frame as received.

    Attributes
    ----------
    sysid, frame_id, time_boot_ms : int
    hfov_deg : float, [deg]
    image : (H, W) uint8 ndarray
    """

    sysid: int
    frame_id: int
    time_boot_ms: int
    hfov_deg: float
    image: np.ndarray


@dataclass
class VideoCounts:
    """What a receiver took and dropped (module docstring); ``bytes`` counts every datagram."""

    datagrams: int = 0
    bytes: int = 0
    frames: int = 0
    corrupt: int = 0
    foreign: int = 0
    late: int = 0
    lost: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counts by name."""
        return dict(vars(self))


@dataclass
class _Partial:
    time_boot_ms: int
    width: int
    height: int
    hfov: int
    chunks: int
    parts: dict[int, bytes] = field(default_factory=dict)


def _newer(a: int, b: int) -> bool:
    """Frame id ``a`` is after ``b`` (uint32 serial arithmetic)."""
    return 0 < (a - b) & 0xFFFFFFFF < 0x80000000


class FrameAssembler:
    """Frames from the datagrams of one vehicle's video link (module docstring).

    Parameters
    ----------
    sysid : int
        The vehicle whose frames are taken; any other's are counted ``foreign``.
    """

    def __init__(self, sysid: int) -> None:
        self.sysid = int(sysid)
        self.counts = VideoCounts()
        self._partial: dict[int, _Partial] = {}
        self._last: int | None = None  # frame id of the newest frame completed
        self._late_run = 0  # datagrams in a row older than it

    def push(self, datagram: bytes) -> VideoFrame | None:
        """Take one datagram; the frame it completes, or None. Never raises on bad input."""
        c = self.counts
        c.datagrams += 1
        c.bytes += len(datagram)
        if len(datagram) < HEADER_BYTES or len(datagram) > MAX_DATAGRAM:
            c.corrupt += 1
            return None
        head = datagram[: HEADER.size]
        magic, version, sysid, fid, tms, w, h, hfov, k, n, _ = HEADER.unpack(head)
        (crc,) = CRC.unpack_from(datagram, HEADER.size)
        body = datagram[HEADER_BYTES:]
        if (
            magic != MAGIC
            or version != VERSION
            or zlib.crc32(body, zlib.crc32(head)) != crc
            or w == 0
            or h == 0
            or n != chunks_of(w, h)
            or k >= n
            or len(body) != min(CHUNK, w * h - k * CHUNK)
        ):
            c.corrupt += 1
            return None
        if sysid != self.sysid:
            c.foreign += 1
            return None
        if self._last is not None and not _newer(fid, self._last):
            c.late += 1
            self._late_run += 1
            if self._late_run <= RESTART_AFTER * n:
                return None
            self._last = None  # a whole run of "old" frames: the sender started again
            self._partial.clear()
        self._late_run = 0
        part = self._partial.get(fid)
        if part is None or (part.width, part.height, part.chunks) != (w, h, n):
            part = self._partial[fid] = _Partial(tms, w, h, hfov, n)
        part.parts[k] = body
        if len(part.parts) < part.chunks:
            if len(self._partial) > IN_FLIGHT:  # the oldest incomplete frame will not come
                oldest = max(self._partial, key=lambda f: (fid - f) & 0xFFFFFFFF)
                del self._partial[oldest]
                c.lost += 1
            return None
        del self._partial[fid]
        for f in [f for f in self._partial if not _newer(f, fid)]:
            del self._partial[f]  # older frames still incomplete: lost
            c.lost += 1
        self._last = fid
        c.frames += 1
        data = b"".join(part.parts[i] for i in range(part.chunks))
        image = np.frombuffer(data, dtype=np.uint8).reshape(part.height, part.width)
        return VideoFrame(self.sysid, fid, part.time_boot_ms, part.hfov / 100.0, image)


__all__ = [
    "CHUNK",
    "HEADER_BYTES",
    "MAX_DATAGRAM",
    "FrameAssembler",
    "VideoCounts",
    "VideoFrame",
    "byte_rate",
    "chunks_of",
    "encode_frame",
    "frame_bytes",
    "parse_address",
]
