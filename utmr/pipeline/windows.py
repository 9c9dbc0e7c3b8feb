"""Square pixel windows around many points at once, as offsets and flat indices.

Points and offsets are ``[x, y]`` in px (x = column, y = row); windows are read row by row.
"""

from __future__ import annotations

import functools

import numpy as np


@functools.lru_cache(maxsize=16)
def square_offsets(radius: int) -> tuple[np.ndarray, ...]:
    """Offsets of every pixel in the square of half-side ``radius``, row by row: dx, dy (int,
    for flat indices), dx, dy as float64, and the float64 matrix (pixels, 2) of [dx, dy]
    (read-only)."""
    d = np.arange(-radius, radius + 1)
    dx = np.tile(d, len(d))
    dy = np.repeat(d, len(d))
    out = (dx, dy, dx.astype(np.float64), dy.astype(np.float64), np.column_stack([dx, dy]).astype(np.float64))
    for a in out:
        a.flags.writeable = False
    return out


def square_indices(shape, start: np.ndarray, half: int) -> np.ndarray:
    """Flat indices (n, pixels) into an image of ``shape`` of the square of half-side ``half``
    around each (int) ``start`` [x, y], clamped to the image near its border."""
    return square_window(shape, start, half)[0]


def square_window(shape, start: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`square_indices` and, when some square reaches beyond the image, which of its
    pixels lie inside (:func:`square_in_frame`); None when every square lies inside."""
    h, w = shape
    dx, dy = square_offsets(half)[:2]
    sx, sy = start.T
    (lo_x, lo_y), (hi_x, hi_y) = start.min(axis=0), start.max(axis=0)
    if lo_x >= half and lo_y >= half and hi_x < w - half and hi_y < h - half:
        return (sy * w + sx)[:, None] + (dy * w + dx), None
    flat = np.minimum(np.maximum(sy[:, None] + dy, 0), h - 1) * w + np.minimum(np.maximum(sx[:, None] + dx, 0), w - 1)
    return flat, square_in_frame(shape, start, half)


def square_in_frame(shape, start: np.ndarray, half: int) -> np.ndarray:
    """(n, pixels) bool: which pixels of the squares of :func:`square_indices` lie inside an
    image of ``shape`` (the others were clamped to its border)."""
    h, w = shape
    dx, dy = square_offsets(half)[:2]
    x = start[:, 0, None] + dx
    y = start[:, 1, None] + dy
    return (x >= 0) & (x < w) & (y >= 0) & (y < h)
