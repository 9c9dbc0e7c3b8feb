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
import math
from dataclasses import dataclass

import numpy as np

from utmr.pipeline.windows import square_offsets, square_window

ITERATIONS = 3  # the centroid's window is re-centred on each estimate in turn
RIDGE = 1e-6  # added to the slopes' normal equations: solvable even for a ring on one line
MIN_DEPTH = 1e-6  # gray levels below the plane that count as dark (rounding errors do not)
MIN_RING_PX = 6  # fewer lumen pixels than this in the ring: no plane, the marker stays
CONVERGED_PX = 1e-3  # a pass that moves no marker farther than this (px) is the last
MAX_DRIFT_PX = 2  # a marker moves at most this far (px, along x and along y) from where it was
NOISE_FLOOR = 0.5  # gray levels: the least noise the ring's residuals are taken to have (uint8 rounding alone is 0.29)


@functools.lru_cache(maxsize=8)
def _moment_terms(reach: int) -> np.ndarray:
    """Per pixel of the square of half-side ``reach`` (:func:`square_offsets` order) the terms
    ``(1, x, y, x^2, y^2, x y)`` (k, 6, px powers), read-only: one product with a row of weights
    gives the weights' sum, first and second moments."""
    dx, dy = square_offsets(reach)[2:4]
    terms = np.column_stack([np.ones_like(dx), dx, dy, dx * dx, dy * dy, dx * dy])
    terms.flags.writeable = False
    return terms


@functools.lru_cache(maxsize=8)
def _flat_offsets(reach: int, width: int) -> np.ndarray:
    """Flat index offsets (k,) of the square of half-side ``reach`` (:func:`square_offsets`
    order) in an image ``width`` px wide (read-only)."""
    dx, dy = square_offsets(reach)[:2]
    flat = dy * width + dx
    flat.flags.writeable = False
    return flat


def _patches(image: np.ndarray, lumen: np.ndarray, pixel: np.ndarray, reach: int):
    """The squares of half-side ``reach`` of ``image`` (as float64; the edge repeated beyond
    the frame) and of ``lumen`` (False beyond the frame) centred on ``pixel`` ((m, 2) int
    [x, y]), each flattened row by row to (m, k)."""
    h, w = image.shape
    xs, ys = pixel.T.tolist()
    if min(xs) >= reach and min(ys) >= reach and max(xs) < w - reach and max(ys) < h - reach:
        flat = np.array([y * w + x for x, y in zip(xs, ys)])[:, None] + _flat_offsets(reach, w)
        return image.ravel()[flat].astype(np.float64), lumen.ravel()[flat]
    flat, in_frame = square_window(image.shape, pixel, reach)
    return image.ravel()[flat].astype(np.float64), lumen.ravel()[flat] & in_frame


def _plane_fit(moments: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least-squares planes ``(a, b, c)`` (m, 3) from each ring's moments ``(n, Sx, Sy, Sxx,
    Syy, Sxy)`` (m, 6) and sums ``(S v, S x v, S y v)`` (m, 3) of its values v: the symmetric
    3 x 3 normal equations solved by their adjugate, with :data:`RIDGE` added to the slopes'
    diagonal terms only (a ring on one line gets no slope across it; the level is not pulled
    towards 0). Plain Python per marker: markers are few."""
    planes = []
    for (n, sx, sy, sxx, syy, sxy), (r0, r1, r2) in zip(moments.tolist(), rhs.tolist()):
        sxx, syy = sxx + RIDGE, syy + RIDGE
        c00, c01, c02 = sxx * syy - sxy * sxy, sy * sxy - sx * syy, sx * sxy - sxx * sy
        c11, c12, c22 = n * syy - sy * sy, sx * sy - n * sxy, n * sxx - sx * sx
        det = n * c00 + sx * c01 + sy * c02
        if not abs(det) > 1e-12:
            det = math.inf  # no plane (an empty ring): such markers stay
        planes.append([(c00 * r0 + c01 * r1 + c02 * r2) / det, (c01 * r0 + c11 * r1 + c12 * r2) / det,
                       (c02 * r0 + c12 * r1 + c22 * r2) / det])
    return np.array(planes)


@functools.lru_cache(maxsize=8)
def _offset_rows(reach: int) -> np.ndarray:
    """The offsets of :func:`square_offsets` ``(reach)`` as (1, 2, k) float64 [[dx], [dy]] px
    (read-only)."""
    rows = np.stack(square_offsets(reach)[2:4])[None]
    rows.flags.writeable = False
    return rows


def _distances(offsets: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """(m, k) distances (px) from each pixel at ``offsets`` ((1, 2, k), :func:`_offset_rows`)
    to the points ``frac`` ((m, 2) [x, y] px), both relative to the same centre pixel."""
    d = offsets - frac[:, :, None]
    d *= d
    r = np.add(d[:, 0], d[:, 1])
    return np.sqrt(r, out=r)


@dataclass(frozen=True)
class Placement:
    """Markers placed by :func:`detrended_centroid`: ``xy`` (m, 2) [x, y] px and ``roundness``
    (m,) of the dark weights that placed each one (smaller over larger principal second moment
    about the weights' own centroid, also for a marker held back by the drift limit: near 1 for
    a round void, near 0 for a dark line such as the wall; NaN for a marker that kept its
    position). ``peak_contrast`` and ``mean_contrast`` (m,) are how far the image lies below the
    plane at the darkest pixel and on average over the lumen pixels within ``radius_px`` + 0.5
    px of the new position, in units of the noise (the standard deviation of the ring's
    residuals about the plane, at least :data:`NOISE_FLOOR` gray levels); NaN where no plane
    was fitted; ``None`` unless asked for. ``peak_depth`` (m,) is the same darkest pixel's
    depth below the plane as a fraction of the plane's level at the new position (NaN where no
    plane was fitted or its level there is not positive; ``None`` unless asked for)."""

    xy: np.ndarray
    roundness: np.ndarray
    peak_contrast: np.ndarray | None = None
    mean_contrast: np.ndarray | None = None
    peak_depth: np.ndarray | None = None


def detrended_centroid(image: np.ndarray, xy: np.ndarray, *, lumen: np.ndarray, radius_px: float = 1.5,
                       ring_width_px: float = 2.2, contrast: bool = False) -> Placement:
    """Markers ``xy`` ((m, 2) [x, y] px) moved to their voids' detrended dark centroids in
    ``image`` (2-D, any numeric type).

    Per marker, a plane ``a + b x + c y`` is fitted by least squares to the ``lumen`` (2-D
    bool, same shape) pixels in a ring around it: centres more than ``radius_px`` + 0.5 px and
    at most ``radius_px`` + 0.5 + ``ring_width_px`` px from the marker. Then, up to
    :data:`ITERATIONS` times (each time around the last result; a pass that moves no marker by
    :data:`CONVERGED_PX` is the last), the marker moves to the
    centroid of the lumen pixels around it, each weighted by how far the image lies below the
    plane there (pixels above it weigh nothing) times a disc of radius ``radius_px`` px with a
    1 px soft edge (full weight within ``radius_px`` - 0.5 px, none beyond ``radius_px`` + 0.5
    px). A marker moves at most :data:`MAX_DRIFT_PX` px along each axis from where it was, and
    keeps its position when its ring holds fewer than :data:`MIN_RING_PX` lumen pixels or
    nothing in reach lies below the plane. Pixels beyond the frame count as outside the lumen.
    Returns the new positions (float64) with the roundness of the weights of the last pass and
    (with ``contrast``) the void's contrast there (:class:`Placement`).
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
        none = np.zeros(0) if contrast else None
        return Placement(xy.copy(), np.zeros(0), none, none, none)
    reach = math.ceil(max(ring_px, radius_px + 1.0 + MAX_DRIFT_PX))  # the whole disc at any drift
    offsets = _offset_rows(reach)
    terms = _moment_terms(reach)
    basis = terms[:, :3]
    pixel = np.rint(xy).astype(int)
    values, inside = _patches(image, lumen, pixel, reach)
    start = xy - pixel  # each marker relative to its patch's centre pixel, px
    low, high = start - MAX_DRIFT_PX, start + MAX_DRIFT_PX
    here = start
    r = _distances(offsets, here)
    edge = radius_px + 0.5
    ring = (inside & (r > edge) & (r <= ring_px)).astype(np.float64)
    ring_moments = ring @ terms
    fitted = ring_moments[:, 0] >= MIN_RING_PX
    plane = _plane_fit(ring_moments, (ring * values) @ basis)
    below = plane @ basis.T - values
    dark = inside & (below > MIN_DEPTH)
    dark &= fitted[:, None]  # markers without a plane weigh nothing, so they stay
    depth = np.where(dark, below, 0.0)
    for step in range(ITERATIONS):
        if step:
            r = _distances(offsets, here)
        weight = np.subtract(edge, r, out=r)  # disc, 1 px soft edge
        np.maximum(weight, 0.0, out=weight)
        np.minimum(weight, 1.0, out=weight)
        weight *= depth
        moments = weight @ terms
        move = moments[:, 0] > 0
        if not move.any():
            break
        new = here.copy()
        np.divide(moments[:, 1:3], moments[:, :1], out=new, where=move[:, None])
        np.maximum(new, low, out=new)
        np.minimum(new, high, out=new)
        converged = step + 1 == ITERATIONS or np.abs(new - here).max() < CONVERGED_PX
        here = new
        if converged:
            break
    placed = pixel + here
    if not contrast:
        return Placement(placed, _roundness(moments, move))
    level = plane[:, 0] + plane[:, 1] * here[:, 0] + plane[:, 2] * here[:, 1]
    peak, mean, depth = _contrast(below, inside & (_distances(offsets, here) <= edge), ring, fitted,
                                  level)
    return Placement(placed, _roundness(moments, move), peak, mean, depth)


def _contrast(below: np.ndarray, disc: np.ndarray, ring: np.ndarray, fitted: np.ndarray, level: np.ndarray):
    """Peak and mean of ``below`` (m, k: plane minus image) over ``disc`` (m, k bool), in units
    of the residuals' standard deviation over ``ring`` (m, k weights 0/1; three degrees of
    freedom go to the plane), and the peak as a fraction of the plane's ``level`` (m,) at the
    marker; NaN where not ``fitted``, the disc is empty or (the fraction) the level is not
    positive."""
    n = ring.sum(axis=1)
    noise = np.sqrt((ring * below * below).sum(axis=1) / np.maximum(n - 3.0, 1.0))
    noise = np.maximum(noise, NOISE_FLOOR)
    count = disc.sum(axis=1)
    ok = fitted & (count > 0)
    peak = np.where(disc, below, -np.inf).max(axis=1, initial=-np.inf)
    mean = np.where(disc, below, 0.0).sum(axis=1) / np.maximum(count, 1)
    lit = ok & (level > 0.0)
    depth = np.where(lit, peak / np.where(lit, level, 1.0), np.nan)
    return np.where(ok, peak / noise, np.nan), np.where(ok, mean / noise, np.nan), depth


def _roundness(moments: np.ndarray, placed: np.ndarray) -> np.ndarray:
    """The smaller over the larger principal second moment about their centroid of weights with
    the moments ``(S, Sx, Sy, Sxx, Syy, Sxy)`` (m, 6): 1 for a round spot, 0 for a line; NaN
    where ``placed`` ((m,) bool) is false. Plain Python per marker: markers are few."""
    roundness = []
    for (total, sx, sy, sxx, syy, sxy), ok in zip(moments.tolist(), placed.tolist()):
        if not ok:
            roundness.append(math.nan)
            continue
        cx, cy = sx / total, sy / total
        xx = sxx / total - cx * cx
        yy = syy / total - cy * cy
        xy = sxy / total - cx * cy
        half_trace = 0.5 * (xx + yy)
        spread = math.sqrt(max(half_trace * half_trace - (xx * yy - xy * xy), 0.0))
        ratio = (half_trace - spread) / max(half_trace + spread, 1e-12)
        roundness.append(min(1.0, max(0.0, ratio)))
    return np.array(roundness)
