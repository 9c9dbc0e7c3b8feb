"""Sub-pixel placement of markers: the dark centroid of each void over a plane fitted to the
lumen around it.

Near the wall the lumen's signal slopes down towards it (the slice cuts less of the round
vessel there), so a plain dark centroid, or the darkest pixel, slides downhill towards the
wall. Fitting a plane to the lumen in a ring around the void and weighting each pixel of the
void by how far it lies below that plane removes the slope's pull.

Points are ``[x, y]`` in px (x = column, y = row, centre of the top-left pixel at (0, 0)).
"""

from __future__ import annotations

import functools

import numpy as np

ITERATIONS = 3  # the window is re-centred on each estimate in turn
RIDGE = 1e-6  # added to the normal equations' diagonal: a ring on one line still gives a plane
MIN_DEPTH = 1e-6  # gray levels below the plane that count as dark (rounding errors do not)
MIN_RING_PX = 6  # fewer lumen pixels than this in the ring: no plane, the marker stays


@functools.lru_cache(maxsize=8)
def _geometry(half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel of a ``2 half + 1`` px square window, row by row: its x and y offsets from the
    centre pixel (px), the plane's terms ``(1, x, y)`` (k, 3) and their pairwise products (k, 9)."""
    oy, ox = (a.ravel().astype(np.float64) for a in np.mgrid[-half:half + 1, -half:half + 1])
    basis = np.column_stack([np.ones_like(ox), ox, oy])
    products = (basis[:, :, None] * basis[:, None, :]).reshape(len(ox), 9)
    for array in (ox, oy, basis, products):
        array.flags.writeable = False
    return ox, oy, basis, products


def _windows(image: np.ndarray, lumen: np.ndarray, ix: np.ndarray, iy: np.ndarray, half: int):
    """The windows of ``image`` (as float64) and of ``lumen`` centred on pixels ``(ix, iy)``,
    each flattened row by row to ``(m, (2 half + 1)^2)``; pixels beyond the frame repeat the
    edge in the image and lie outside the lumen."""
    rows, cols = image.shape
    m = len(ix)
    if ix.min() >= half and iy.min() >= half and ix.max() < cols - half and iy.max() < rows - half:
        offsets = (np.arange(-half, half + 1)[:, None] * cols + np.arange(-half, half + 1)[None, :]).ravel()
        flat = (iy * cols + ix)[:, None] + offsets[None, :]
        return np.take(image.ravel(), flat).astype(np.float64), np.take(lumen.ravel(), flat)
    offsets = np.arange(-half, half + 1)
    r = iy[:, None] + offsets[None, :]
    c = ix[:, None] + offsets[None, :]
    in_frame = ((r >= 0) & (r < rows))[:, :, None] & ((c >= 0) & (c < cols))[:, None, :]
    r = np.minimum(np.maximum(r, 0), rows - 1)[:, :, None]
    c = np.minimum(np.maximum(c, 0), cols - 1)[:, None, :]
    return image[r, c].reshape(m, -1).astype(np.float64), (lumen[r, c] & in_frame).reshape(m, -1)


def detrended_centroid(image: np.ndarray, xy: np.ndarray, *, lumen: np.ndarray, radius_px: float = 1.5,
                       ring_px: float = 4.0) -> np.ndarray:
    """Markers ``xy`` ((m, 2) [x, y] px) moved to their voids' detrended dark centroids in
    ``image`` (2-D, any numeric type).

    Per marker, :data:`ITERATIONS` times (each time around the last result): a plane
    ``a + b x + c y`` is fitted by least squares to the ``lumen`` (2-D bool, same shape) pixels
    whose centres lie more than ``radius_px`` + 0.5 px and at most ``ring_px`` px from the
    marker; the new position is the centroid of the lumen pixels around the marker, each
    weighted by how far the image lies below the plane there (pixels above it weigh nothing)
    times a disc of radius ``radius_px`` px with a 1 px soft edge (full weight within
    ``radius_px`` - 0.5 px, none beyond ``radius_px`` + 0.5 px). A marker keeps its position
    when its ring holds fewer than :data:`MIN_RING_PX` lumen pixels or nothing in reach lies
    below the plane. Pixels beyond the frame count as outside the lumen. Returns a new (m, 2)
    float64 array.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    image = np.asarray(image)
    lumen = np.asarray(lumen, dtype=bool)
    if image.ndim != 2 or lumen.shape != image.shape:
        raise ValueError(f"image {image.shape} and lumen {lumen.shape} must be 2-D and of one shape")
    if not 0.0 < radius_px < ring_px:
        raise ValueError(f"need 0 < radius_px < ring_px, got {radius_px} and {ring_px} px")
    out = xy.copy()
    if len(xy) == 0:
        return out
    half = int(np.ceil(ring_px))
    ox, oy, basis, products = _geometry(half)
    rows, cols = image.shape
    for _ in range(ITERATIONS):
        ix = np.minimum(np.maximum(np.rint(out[:, 0]).astype(int), 0), cols - 1)
        iy = np.minimum(np.maximum(np.rint(out[:, 1]).astype(int), 0), rows - 1)
        values, inside = _windows(image, lumen, ix, iy, half)
        r = np.hypot(ox - (out[:, 0] - ix)[:, None], oy - (out[:, 1] - iy)[:, None])
        ring = (inside & (r > radius_px + 0.5) & (r <= ring_px)).astype(np.float64)
        normal = (ring @ products).reshape(-1, 3, 3) + RIDGE * np.eye(3)
        fitted = ring.sum(axis=1) >= MIN_RING_PX
        coef = np.linalg.solve(normal, ((ring * values) @ basis)[:, :, None])[:, :, 0]
        below = coef @ basis.T - values
        taper = np.minimum(np.maximum(radius_px + 0.5 - r, 0.0), 1.0)  # a disc with a 1 px soft edge: no pixel jumps in or out
        weight = np.where(inside & (below > MIN_DEPTH), below * taper, 0.0)
        total = weight.sum(axis=1)
        move = fitted & (total > 0)
        if not move.any():
            break
        safe = np.where(move, total, 1.0)
        out[move, 0] = (ix + (weight @ ox) / safe)[move]
        out[move, 1] = (iy + (weight @ oy) / safe)[move]
    return out
