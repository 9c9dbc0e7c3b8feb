"""Stage 1: gray-level slicing of a uint8 frame (and the log histogram shown beside it).

All operations are one 256-entry lookup table applied with ``cv2.LUT``: optional histogram
equalisation, then a brightness ``offset`` added to every level and a ``boost`` added to the
levels inside ``boost_range``. Every step saturates at 0 and 255 (no wrap-around).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

_LEVELS = np.arange(256, dtype=np.int32)


def histogram(image: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Counts of the 256 gray levels of a uint8 ``image`` (``(256,)`` int64), optionally only
    where ``mask`` (same shape, nonzero = counted)."""
    counts = cv2.calcHist([image], [0], None if mask is None else mask.astype(np.uint8, copy=False),
                          [256], [0, 256])
    return counts.ravel().astype(np.int64)


def log_histogram(image: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """``log(1 + count)`` of each of the 256 gray levels (``(256,)`` float64), for display."""
    return np.log1p(histogram(image, mask).astype(np.float64))


def equalization_lut(counts: np.ndarray) -> np.ndarray:
    """The histogram-equalisation table (``(256,)`` uint8) for a 256-bin histogram, with the
    same formula as ``cv2.equalizeHist``: levels spread by their cumulative count, the lowest
    occupied level mapped to 0. A histogram with one occupied level (or none) gives the
    identity."""
    counts = np.asarray(counts, dtype=np.int64)
    nonzero = np.flatnonzero(counts)
    total = int(counts.sum())
    if nonzero.size < 2:
        return _LEVELS.astype(np.uint8)
    first = int(counts[nonzero[0]])
    scale = 255.0 / (total - first)
    cdf = np.cumsum(counts) - first
    return np.clip(np.rint(cdf * scale), 0, 255).astype(np.uint8)


def slicing_lut(*, offset: int = 0, boost_range: tuple[int, int] = (0, 255), boost: int = 0) -> np.ndarray:
    """The slicing table (``(256,)`` uint8): ``v + offset``, plus ``boost`` when the input level
    ``v`` lies in ``boost_range`` (inclusive), saturated to 0..255. Offsets and boosts are in
    gray levels and may be negative. Cached; read-only."""
    return _slicing_lut(int(offset), (int(boost_range[0]), int(boost_range[1])), int(boost))


@functools.lru_cache(maxsize=64)
def _slicing_lut(offset: int, boost_range: tuple[int, int], boost: int) -> np.ndarray:
    lo, hi = boost_range
    out = _LEVELS + int(offset)
    inside = (_LEVELS >= lo) & (_LEVELS <= hi)
    out = out + np.where(inside, int(boost), 0)
    lut = np.clip(out, 0, 255).astype(np.uint8)
    lut.setflags(write=False)
    return lut


def gray_slice(image: np.ndarray, *, offset: int = 0, boost_range: tuple[int, int] = (0, 255),
               boost: int = 0, equalize: bool = False, mask: np.ndarray | None = None) -> np.ndarray:
    """Apply stage 1 to a 2-D uint8 ``image`` and return a new uint8 image.

    With ``equalize`` the levels are first histogram-equalised (histogram taken where ``mask``
    is nonzero if a mask is given); ``offset`` and ``boost`` then act on the equalised levels.
    """
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"gray_slice needs a 2-D uint8 image, got {image.dtype} {image.shape}")
    lut = slicing_lut(offset=offset, boost_range=boost_range, boost=boost)
    if equalize:
        lut = lut[equalization_lut(histogram(image, mask))]
    return cv2.LUT(image, lut)
