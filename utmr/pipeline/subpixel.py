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
from dataclasses import dataclass

import numpy as np

from utmr.pipeline.windows import square_in_frame, square_indices, square_offsets

ITERATIONS = 3  # the centroid's window is re-centred on each estimate in turn
RIDGE = 1e-6  # added to the normal equations' diagonal: a ring on one line still gives a plane
MIN_DEPTH = 1e-6  # gray levels below the plane that count as dark (rounding errors do not)
MIN_RING_PX = 6  # fewer lumen pixels than this in the ring: no plane, the marker stays
MAX_DRIFT_PX = 2  # a marker moves at most this far (px, along x and along y) from where it was


@functools.lru_cache(maxsize=8)
def _plane_terms(reach: int) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel of the square of half-side ``reach`` (:func:`square_offsets` order): the
    plane's terms ``(1, x, y)`` (k, 3) and their pairwise products (k, 9), read-only."""
    dx, dy = square_offsets(reach)[2:4]
    basis = np.column_stack([np.ones_like(dx), dx, dy])
    products = (basis[:, :, None] * basis[:, None, :]).reshape(len(dx), 9)
    for array in (basis, products):
        array.flags.writeable = False
    return basis, products


def _patches(image: np.ndarray, lumen: np.ndarray, pixel: np.ndarray, reach: int):
    """The squares of half-side ``reach`` of ``image`` (as float64; the edge repeated beyond
    the frame) and of ``lumen`` (False beyond the frame) centred on ``pixel`` ((m, 2) int
    [x, y]), each flattened row by row to (m, k)."""
    flat = square_indices(image.shape, pixel, reach)
    inside = np.take(lumen.ravel(), flat) & square_in_frame(image.shape, pixel, reach)
    return np.take(image.ravel(), flat).astype(np.float64), inside


def _distances(offsets: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """(m, k) distances (px) from each pixel at ``offsets`` ((k, 2)) to the points ``frac``
    ((m, 2) [x, y] px), both relative to the same centre pixel."""
    dx = offsets[:, 0] - frac[:, 0, None]
    dy = offsets[:, 1] - frac[:, 1, None]
    return np.sqrt(dx * dx + dy * dy)


@dataclass(frozen=True)
class Placement:
    """Markers placed by :func:`detrended_centroid`: ``xy`` (m, 2) [x, y] px and ``roundness``
    (m,) of the dark weights that placed each one (smaller over larger principal second moment:
    near 1 for a round void, near 0 for a dark line such as the wall; NaN for a marker that
    kept its position)."""

    xy: np.ndarray
    roundness: np.ndarray


def detrended_centroid(image: np.ndarray, xy: np.ndarray, *, lumen: np.ndarray, radius_px: float = 1.5,
                       ring_width_px: float = 2.2) -> Placement:
    """Markers ``xy`` ((m, 2) [x, y] px) moved to their voids' detrended dark centroids in
    ``image`` (2-D, any numeric type).

    Per marker, a plane ``a + b x + c y`` is fitted by least squares to the ``lumen`` (2-D
    bool, same shape) pixels in a ring around it: centres more than ``radius_px`` + 0.5 px and
    at most ``radius_px`` + 0.5 + ``ring_width_px`` px from the marker. Then,
    :data:`ITERATIONS` times (each time around the last result), the marker moves to the
    centroid of the lumen pixels around it, each weighted by how far the image lies below the
    plane there (pixels above it weigh nothing) times a disc of radius ``radius_px`` px with a
    1 px soft edge (full weight within ``radius_px`` - 0.5 px, none beyond ``radius_px`` + 0.5
    px). A marker moves at most :data:`MAX_DRIFT_PX` px along each axis from where it was, and
    keeps its position when its ring holds fewer than :data:`MIN_RING_PX` lumen pixels or
    nothing in reach lies below the plane. Pixels beyond the frame count as outside the lumen.
    Returns the new positions (float64) with the roundness of the weights of the last pass
    (:class:`Placement`).
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    image = np.asarray(image)
    lumen = np.asarray(lumen, dtype=bool)
    if image.ndim != 2 or lumen.shape != image.shape:
        raise ValueError(f"image {image.shape} and lumen {lumen.shape} must be 2-D and of one shape")
    if not (radius_px > 0.0 and ring_width_px >= 1.0):
        raise ValueError(f"need radius_px > 0 and ring_width_px >= 1, got {radius_px} and {ring_width_px} px")
    ring_px = radius_px + 0.5 + ring_width_px
    if len(xy) == 0:
        return Placement(xy.copy(), np.zeros(0))
    reach = int(np.ceil(max(ring_px, radius_px + 1.0 + MAX_DRIFT_PX)))  # the whole disc at any drift
    offsets = square_offsets(reach)[4]
    basis, products = _plane_terms(reach)
    pixel = np.rint(xy).astype(int)
    values, inside = _patches(image, lumen, pixel, reach)
    start = xy - pixel  # each marker relative to its patch's centre pixel, px
    here = start.copy()
    r = _distances(offsets, here)
    ring = (inside & (r > radius_px + 0.5) & (r <= ring_px)).astype(np.float64)
    normal = (ring @ products).reshape(-1, 3, 3) + RIDGE * np.eye(3)
    fitted = ring.sum(axis=1) >= MIN_RING_PX
    plane = np.linalg.solve(normal, ((ring * values) @ basis)[:, :, None])[:, :, 0]
    depth = np.where(inside, plane @ basis.T - values, 0.0)
    depth[depth <= MIN_DEPTH] = 0.0
    for step in range(ITERATIONS):
        if step:
            r = _distances(offsets, here)
        weight = depth * np.minimum(np.maximum(radius_px + 0.5 - r, 0.0), 1.0)  # disc, 1 px soft edge
        total = weight.sum(axis=1)
        move = fitted & (total > 0)
        if not move.any():
            break
        here[move] = ((weight @ offsets) / np.where(move, total, 1.0)[:, None])[move]
        np.clip(here, start - MAX_DRIFT_PX, start + MAX_DRIFT_PX, out=here)
    placed = pixel + here
    roundness = np.full(len(xy), np.nan)
    if move.any():
        roundness[move] = _roundness(weight[move], offsets, here[move])
    return Placement(placed, roundness)


def _roundness(weight: np.ndarray, offsets: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The smaller over the larger principal second moment of each row of ``weight`` (m, k)
    spread over ``offsets`` (k, 2) about ``centre`` (m, 2): 1 for a round spot, 0 for a line."""
    total = weight.sum(axis=1)
    dx = offsets[:, 0] - centre[:, 0, None]
    dy = offsets[:, 1] - centre[:, 1, None]
    xx = (weight * dx * dx).sum(axis=1) / total
    yy = (weight * dy * dy).sum(axis=1) / total
    xy = (weight * dx * dy).sum(axis=1) / total
    half_trace = 0.5 * (xx + yy)
    spread = np.sqrt(np.maximum(half_trace**2 - (xx * yy - xy * xy), 0.0))
    return (half_trace - spread) / np.maximum(half_trace + spread, 1e-12)
