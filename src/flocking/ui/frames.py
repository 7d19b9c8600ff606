"""Frames of an array inside a ``.npz`` read one at a time, never the whole array.

``np.load`` of an npz member reads the member whole; a million-agent run's ``q`` does not fit.
The member is an ``.npy`` file (C order: frame ``k`` of a (T, ...) array is one contiguous block),
so after its header the frames are read straight from the (decompressing) zip stream.
"""

from __future__ import annotations

import threading
import zipfile
from pathlib import Path

import numpy as np


class NpzFrames:
    """The leading-axis frames of array ``key`` of the npz file ``path``.

    Parameters
    ----------
    path : Path
        An ``.npz`` file (compressed or not).
    key : str
        The array's name (its member is ``key + ".npy"``).

    Attributes
    ----------
    shape : tuple of int
        ``(T, ...)``: the whole array's shape.
    dtype : numpy.dtype
    """

    def __init__(self, path: Path, key: str):
        self._zip = zipfile.ZipFile(path)
        self._fh = self._zip.open(key + ".npy")
        version = np.lib.format.read_magic(self._fh)
        header = (
            np.lib.format.read_array_header_1_0
            if version == (1, 0)
            else np.lib.format.read_array_header_2_0
        )
        shape, fortran, dtype = header(self._fh, max_header_size=100_000)
        if fortran or dtype.hasobject or len(shape) < 1:
            self.close()
            raise ValueError(f"{key}: not a C-ordered numeric array")
        self.shape = tuple(int(s) for s in shape)
        self.dtype = dtype
        self._start = self._fh.tell()
        self._frame_items = int(np.prod(self.shape[1:], dtype=np.int64))
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return self.shape[0]

    def read(self, start: int, count: int) -> np.ndarray:
        """Frames ``start .. start + count - 1`` (clipped to the array), shape
        ``(count, ...)``; reading on from the last frame read is sequential, reading back
        decompresses the member again from its start."""
        start = max(0, min(int(start), len(self)))
        count = max(0, min(int(count), len(self) - start))
        nbytes = self._frame_items * self.dtype.itemsize
        with self._lock:
            self._fh.seek(self._start + start * nbytes)
            data = self._fh.read(count * nbytes)
        if len(data) != count * nbytes:
            raise ValueError("truncated array")
        return np.frombuffer(data, dtype=self.dtype).reshape((count, *self.shape[1:]))

    def close(self) -> None:
        """Close the member and the zip file."""
        self._fh.close()
        self._zip.close()
