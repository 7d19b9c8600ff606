"""Local image entropy, the paper's second cue (Sec. 5.3 names "image entropy" only).

The Shannon entropy of the gray levels in a ``w x w`` window around each pixel, with the levels
quantised into ``B`` bins of equal width:

    H(u, v) = - sum_b p_b log2 p_b,   p_b = (1 / w^2) #{pixels of the window in bin b},

in bits, between 0 (a uniform patch) and ``log2 B``. Each ``p_b`` is a box filter of the bin's
indicator image, so the whole map costs ``B`` box filters.
"""

from __future__ import annotations

import numpy as np


def local_entropy(image: np.ndarray, window: int = 9, bins: int = 16) -> np.ndarray:
    """Entropy map of a gray image.

    Parameters
    ----------
    image : (H, W) uint8 ndarray
    window : int, [px]
        Side of the square window (odd).
    bins : int
        Number of gray-level bins over 0..255.

    Returns
    -------
    (H, W) float32 ndarray, [bit]
    """
    import cv2

    q = (image.astype(np.uint16) * bins) >> 8  # bin index 0..bins-1
    out = np.zeros(image.shape, dtype=np.float32)
    for b in range(bins):
        p = cv2.boxFilter((q == b).astype(np.float32), -1, (window, window),
                          borderType=cv2.BORDER_REFLECT)  # fmt: skip
        with np.errstate(divide="ignore", invalid="ignore"):
            out -= np.where(p > 1e-6, p * np.log2(np.maximum(p, 1e-6)), 0.0)
    return out


__all__ = ["local_entropy"]
