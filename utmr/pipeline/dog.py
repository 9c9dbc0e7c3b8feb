"""Marker candidates from local contrast: a difference of Gaussians (DoG) and the image's curvature.

A marker is a small dark void in the bright lumen. ``blur(sigma_large) - blur(sigma_small)`` is
positive where a spot is darker than its surroundings, whatever the lumen's brightness there,
so one fixed threshold on it finds faint voids in an uneven lumen that global gray-level
thresholds (:func:`~utmr.pipeline.markers.detect_blobs`) miss.

The DoG also answers along the lumen's edge (the dark wall or background beside it) and on
noise. Three optional tests tell voids apart, each off at its default:

* noise units: the DoG response and the curvature are divided by their robust spread
  (1.4826 x the median absolute deviation) over the lumen's interior (the mask shrunk by 3 px;
  the whole search area without a mask or when that interior is under 50 px), so thresholds read as signal-to-noise ratios whatever
  the scan's window and noise;
* curvature: the smaller principal curvature of the image blurred by ``curvature_sigma_px``
  (the Hessian's smaller eigenvalue, positive at a dark spot). A spot curves upward in every
  direction; a straight edge or a dark line (the wall) curves in one only, so its smaller
  curvature is near zero, while a void touching the wall still curves along it;
* depth: a void removes part of the lumen's signal; a spot darker than ``1 - max_depth`` of
  the lumen level around it (the mean of the mask's pixels weighted by the large Gaussian) is
  wall or background, not a void in the lumen.

Conventions as in :mod:`.markers`: a point is ``[x, y]`` in px (x = column, y = row), the
centre of the top-left pixel is ``(0.0, 0.0)``; ``roi`` is ``(x0, y0, x1, y1)``, end excluded.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from utmr.pipeline.markers import (_CROSS, Candidates, _clip_roi, _neighbourhoods, _vertex_offsets, checked_mask,
                                   plateau_peaks, refine_dark_centroid)
from utmr.pipeline.vessel_mask import grow_into_bright
from utmr.pipeline.windows import square_offsets

DOG_SOURCE = -2
"""``Candidates.source`` value of a candidate found by :func:`detect_dog`."""


PEAK_MAPS = ("dog", "curvature")
"""Maps whose local maxima :func:`detect_dog` takes for candidates."""

REFINEMENTS = ("parabola", "centroid")
"""How :func:`detect_dog` places a candidate's centre to sub-pixel."""

NOISE_INSET_PX = 3
"""The lumen's interior, where the noise is measured, is the mask shrunk by this many px."""

MIN_NOISE_PIXELS = 50
"""Fewer interior pixels than this and the noise is measured over the whole search area."""

VOID_REACH_PX = 4
"""A candidate's void size is measured within this many px of it."""

MIN_LUMEN_WEIGHT = 0.05
"""A spot whose Gaussian window holds less lumen than this fraction has no lumen level (it fails
the depth test)."""

NOISE_SAMPLES = 2000
"""The noise is measured on about this many evenly spaced pixels at most."""

_INSET_KERNEL = np.ones((2 * NOISE_INSET_PX + 1,) * 2, np.uint8)
"""The square (side ``2 * NOISE_INSET_PX + 1`` px) that shrinks the lumen to its interior."""


def detect_dog(
    image: np.ndarray,
    *,
    sigma_small_px: float,
    sigma_large_px: float,
    threshold: float,
    min_separation_px: int,
    max_elongation: float = 10.0,
    roi=None,
    mask=None,
    peak_map: str = "dog",
    min_snr: float = 0.0,
    curvature_sigma_px: float = 1.0,
    min_curvature_snr: float = 0.0,
    max_depth: float = 1.0,
    search_margin_px: int = 0,
    refine: str = "parabola",
    lumen_grow_px: int = 0,
    lumen_grow_level: float = 0.5,
) -> Candidates:
    """Dark spots as local maxima of ``blur_large - blur_small`` (Gaussian blurs of ``image``)
    or of the image's smaller principal curvature, kept when they pass the tests below.

    ``image`` (rows, cols), any numeric type (taken as float32 gray levels); ``sigma_small_px``
    < ``sigma_large_px`` Gaussian standard deviations in px; ``threshold`` the least DoG
    response in gray levels; ``min_separation_px`` (>= 1) the half-side in px of the square in
    which a peak must be the largest (a plateau of touching equal peaks gives one candidate).
    ``max_elongation`` (>= 1) is the largest ratio of the peak map's two principal curvatures
    at a peak (from its 3 x 3 neighbourhood, as in Lowe's edge-response test): a spot has about
    1, a ridge along a dark line such as the rim of a wall much more, and is dropped.
    ``roi`` limits where centres may lie (the blurs see it grown by three of the largest
    sigma and by the margin below); ``mask`` (rows, cols) bool, when given, is the lumen: first grown by up to
    ``lumen_grow_px`` px into neighbours at least ``lumen_grow_level`` (0..1) times its median
    gray level (:func:`~utmr.pipeline.vessel_mask.grow_into_bright`: the bright rim along the
    wall a mask from edges leaves out, not the dark wall), it drops candidates whose nearest
    pixel is more than ``search_margin_px`` (int px, >= 0) outside it (a margin reaches voids
    on the wall) and is where noise and lumen level are measured.

    ``peak_map`` ("dog" or "curvature") is the map whose maxima are candidates; ``min_snr``
    the least DoG response and ``min_curvature_snr`` the least smaller curvature (image
    blurred by ``curvature_sigma_px``), both in noise units (see the module docstring; 0 = no
    test); ``max_depth`` (0..1, 1 = no test; needs a mask) the largest fraction of the lumen
    level a void may remove, measured on the small blur (a spot with hardly any lumen within
    ``4 * sigma_large_px`` fails it).

    ``refine`` places centres to sub-pixel: "parabola" through each peak and its neighbours
    along x and y of the peak map, or "centroid": the void's dark centroid
    (:func:`~utmr.pipeline.markers.refine_dark_centroid`, within the lumen when a mask is
    given, so the dark wall beside a void does not pull its centre; a candidate with no lumen
    darkness around it keeps the parabola's centre). The score is the DoG response relative to
    the surroundings' level (``response / blur_large``, clipped to [0, 1]); the size (px) is the
    diameter of a disc as large as the void: the pixels within 4 px darker than halfway between
    the surroundings' level and the void's darkest pixel.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {img.shape}")
    if not 0 < sigma_small_px < sigma_large_px:
        raise ValueError(
            f"DoG needs 0 < sigma_small_px < sigma_large_px, got {sigma_small_px} and {sigma_large_px}"
        )
    if int(min_separation_px) < 1:
        raise ValueError(f"min_separation_px must be at least 1, got {min_separation_px}")
    if float(max_elongation) < 1.0:
        raise ValueError(f"max_elongation must be at least 1, got {max_elongation}")
    if peak_map not in PEAK_MAPS:
        raise ValueError(f"peak_map must be one of {', '.join(PEAK_MAPS)}, got {peak_map!r}")
    if curvature_sigma_px <= 0:
        raise ValueError(f"curvature_sigma_px must be positive, got {curvature_sigma_px}")
    if not 0.0 <= max_depth <= 1.0:
        raise ValueError(f"max_depth must lie in 0..1, got {max_depth}")
    if int(search_margin_px) < 0:
        raise ValueError(f"search_margin_px must be at least 0, got {search_margin_px}")
    if refine not in REFINEMENTS:
        raise ValueError(f"refine must be one of {', '.join(REFINEMENTS)}, got {refine!r}")
    if int(lumen_grow_px) < 0:
        raise ValueError(f"lumen_grow_px must be at least 0, got {lumen_grow_px}")
    if not 0.0 <= lumen_grow_level <= 1.0:
        raise ValueError(f"lumen_grow_level must lie in 0..1, got {lumen_grow_level}")
    m = checked_mask(mask, img.shape)
    x0, y0, x1, y1 = _clip_roi(roi, img.shape)
    if x1 <= x0 or y1 <= y0:
        return Candidates.empty()
    pad = int(np.ceil(3.0 * max(sigma_large_px, curvature_sigma_px))) + 1 + int(search_margin_px)
    cx0, cy0 = max(x0 - pad, 0), max(y0 - pad, 0)
    cx1, cy1 = min(x1 + pad, img.shape[1]), min(y1 + pad, img.shape[0])
    window = (slice(cy0, cy1), slice(cx0, cx1))
    crop = img[window].astype(np.float32)
    lumen = None if m is None else _grown_lumen(m, img, window, int(lumen_grow_px), float(lumen_grow_level))
    large = _blur(crop, sigma_large_px)
    small = _blur(crop, sigma_small_px)
    response = large - small
    curvature = None
    if peak_map == "curvature" or min_curvature_snr > 0:
        curvature = smaller_curvature(crop, curvature_sigma_px)
    noisy = min_snr > 0 or min_curvature_snr > 0 or peak_map == "curvature"
    interior = _interior(lumen) if noisy else None
    curvature_noise = None if curvature is None else _noise(curvature, interior)
    peak = response if peak_map == "dog" else curvature / curvature_noise
    side = 2 * int(min_separation_px) + 1
    peaks = (peak >= cv2.dilate(peak, np.ones((side, side), np.uint8))) & (response >= threshold)
    if min_curvature_snr > 0:
        peaks &= curvature >= min_curvature_snr * curvature_noise
    # only peaks whose pixel lies in the ROI (and near enough the mask)
    inner = np.zeros_like(peaks)
    inner[y0 - cy0:y1 - cy0, x0 - cx0:x1 - cx0] = True
    peaks &= inner
    search = None if lumen is None else _grown(lumen, int(search_margin_px))
    if search is not None:
        peaks &= search
    # the response's noise (a median) only when a peak is left for its test
    if min_snr > 0 and peaks.any():
        peaks &= response >= min_snr * _noise(response, interior)
    flat = plateau_peaks(peaks)
    if flat.size == 0:
        return Candidates.empty()
    ys, xs = np.divmod(flat, response.shape[1])
    around, inner = _neighbourhoods(peak, ys, xs)
    spot = _spot_like(around, float(max_elongation))
    ys, xs, around, inner = ys[spot], xs[spot], around[spot], inner[spot]
    if max_depth < 1.0 and lumen is not None and ys.size:
        deep_enough = small[ys, xs] >= (1.0 - max_depth) * _lumen_level_at(crop, lumen, ys, xs, sigma_large_px)
        ys, xs, around, inner = ys[deep_enough], xs[deep_enough], around[deep_enough], inner[deep_enough]
    if ys.size == 0:
        return Candidates.empty()
    size = _void_diameter_at(crop, large, ys, xs)
    start = np.array((xs, ys)).T
    local = start + _vertex_offsets(around, inner)
    if refine == "centroid":
        start = start.astype(np.float64)
        centred, _ = refine_dark_centroid(crop, start, size, mask=lumen)
        moved = np.any(centred != start, axis=1)
        local[moved] = centred[moved]
    xy = local + np.array([cx0, cy0])
    value = response[ys, xs].astype(np.float64)
    # np.clip(..., 0.0, 1.0) as two ufuncs (the same values, a zero's sign included)
    score = np.minimum(1.0, np.maximum(0.0, value / np.maximum(large[ys, xs].astype(np.float64), 1.0)))
    return Candidates(xy=xy, score=score, source=np.full(len(value), DOG_SOURCE, int), size_px=size)


def _blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), float(sigma_px), borderType=cv2.BORDER_REPLICATE)


def smaller_curvature(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """The smaller eigenvalue of the Hessian of ``image`` (float32) blurred by ``sigma_px``
    (3 x 3 Sobel second derivatives; gray levels per px², 4 times the finite differences):
    positive where the image curves upward in every direction (a dark spot), near zero along an
    edge or a line."""
    blurred = _blur(np.asarray(image, np.float32), sigma_px)
    dxx = cv2.Sobel(blurred, cv2.CV_32F, 2, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    dyy = cv2.Sobel(blurred, cv2.CV_32F, 0, 2, ksize=3, borderType=cv2.BORDER_REPLICATE)
    dxy = cv2.Sobel(blurred, cv2.CV_32F, 1, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    # 0.5 * (dxx + dyy - sqrt((dxx - dyy)² + 4 dxy dxy)), in place (the same float32 steps)
    root = np.subtract(dxx, dyy)
    root *= root
    dxy4 = np.multiply(dxy, np.float32(4.0), out=blurred)
    dxy4 *= dxy
    root += dxy4
    np.sqrt(root, out=root)
    out = np.add(dxx, dyy, out=dxx)
    out -= root
    out *= np.float32(0.5)
    return out


def _interior(lumen: np.ndarray | None) -> np.ndarray | None:
    """The lumen shrunk by :data:`NOISE_INSET_PX` (None: too small, or no lumen given)."""
    if lumen is None:
        return None
    inside = cv2.erode(lumen.view(np.uint8), _INSET_KERNEL).view(bool)
    return inside if np.count_nonzero(inside) >= MIN_NOISE_PIXELS else None


def _noise(values: np.ndarray, where: np.ndarray | None) -> float:
    """1.4826 x the median absolute deviation of ``values`` (finite) at ``where`` (everywhere
    if None), from a sample (:func:`robust_centre_and_spread`); at least 1e-6."""
    return robust_centre_and_spread(values, where, floor=1e-6)[1]


def robust_centre_and_spread(values: np.ndarray, where: np.ndarray | None, *, floor: float) -> tuple[float, float]:
    """The median of ``values`` (finite) at ``where`` (everywhere if None) and 1.4826 x the
    median absolute deviation about it (at least ``floor``), from every k-th pixel (k such that
    about :data:`NOISE_SAMPLES` of them are used)."""
    n = values.size if where is None else int(np.count_nonzero(where))
    stride = max(1, n // NOISE_SAMPLES)
    v = values.ravel()[::stride] if where is None else values.ravel()[::stride][where.ravel()[::stride]]
    centre = _median(v)
    return float(centre), max(1.4826 * float(_median(np.abs(v - centre))), floor)


def _median(v: np.ndarray):
    """``np.median`` of a 1-D float32 or float64 array of finite values (the same number, in
    ``v``'s type, up to the sign of a zero; NaN if empty), read off ``cv2.sort`` (without
    ``np.median``'s NaN check; sorting a few thousand values in OpenCV takes about half the time
    of numpy's partition around the middle)."""
    half = v.size // 2
    if v.size == 0:
        return np.mean(v)
    ordered = cv2.sort(v.reshape(1, -1), cv2.SORT_EVERY_ROW | cv2.SORT_ASCENDING)[0]
    if v.size % 2:
        return ordered[half]
    # the mean of the two as np.mean takes it (its sum starts at +0)
    return (ordered[half - 1] + ordered[half] + 0.0) / 2


def _grown_lumen(mask: np.ndarray, image: np.ndarray, window: tuple[slice, slice], steps: int,
                 level: float) -> np.ndarray:
    """``grow_into_bright(mask, image, ...)`` inside ``window`` (rows, cols slices), a new
    contiguous bool array. When the window holds every mask pixel and the mask's bounding box
    grown by ``steps`` px (or reaches the image's border where that box would leave it), the
    growth is computed on the window alone (the same pixels: the median level is the mask's
    and no growth reaches past the window); otherwise on the whole frame."""
    part = mask[window]
    if steps < 1:
        return np.ascontiguousarray(part)
    rows, cols = mask.shape
    y0, y1, x0, x1 = window[0].start, window[0].stop, window[1].start, window[1].stop
    x, y, w, h = cv2.boundingRect(part.view(np.uint8))
    inside = (w > 0 and np.count_nonzero(part) == cv2.countNonZero(mask.view(np.uint8))
              and (x >= steps or x0 == 0) and (y >= steps or y0 == 0)
              and (x + w + steps <= x1 - x0 or x1 == cols) and (y + h + steps <= y1 - y0 or y1 == rows))
    if inside:
        return grow_into_bright(part, image[window], steps=steps, level=level)
    return np.ascontiguousarray(grow_into_bright(mask, image, steps=steps, level=level)[window])


def _lumen_level_at(image: np.ndarray, lumen: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                    sigma_px: float) -> np.ndarray:
    """At the pixels (ys, xs): the mean of ``image`` over the ``lumen`` pixels within
    ``4 * sigma_px`` px, Gaussian-weighted (``sigma_px``; normalised convolution, edge pixels
    replicated); infinite where the lumen holds less than :data:`MIN_LUMEN_WEIGHT` of the
    window's weight."""
    dy, dx, g = _gaussian_window(float(sigma_px))
    flat = _clamped_indices(image.shape, ys, xs, dy, dx)
    weight = lumen.ravel()[flat] * g
    total = weight.sum(axis=1)
    return np.where(total >= MIN_LUMEN_WEIGHT, (image.ravel()[flat] * weight).sum(axis=1) / np.maximum(total, 1e-12),
                    np.inf)


def _clamped_indices(shape, ys: np.ndarray, xs: np.ndarray, dy: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """Flat (row-major) indices (n, pixels) into an array of ``shape`` of the pixels (ys + dy,
    xs + dx) (offsets in px per pixel of a window), clamped to the array (edge pixels
    replicated)."""
    h, w = shape
    return (np.minimum(np.maximum(ys[:, None] + dy, 0), h - 1) * w
            + np.minimum(np.maximum(xs[:, None] + dx, 0), w - 1))


@functools.lru_cache(maxsize=8)
def _gaussian_window(sigma_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The square of half-side ``ceil(4 * sigma_px)`` px, row by row: offsets dy, dx (int) and
    the Gaussian weights (``sigma_px``) summing to 1. Cached; read-only."""
    dx, dy = square_offsets(int(np.ceil(4.0 * sigma_px)))[:2]
    g = np.exp(-(dx * dx + dy * dy) / (2.0 * sigma_px * sigma_px))
    g /= g.sum()
    g.flags.writeable = False
    return dy, dx, g


@functools.lru_cache(maxsize=1)
def _void_window() -> tuple[np.ndarray, np.ndarray, int]:
    """The pixels within :data:`VOID_REACH_PX` px: offsets dy, dx (int), those within 1.5 px
    first (then row by row), and how many lie within 1.5 px. Cached; read-only."""
    dx, dy = square_offsets(VOID_REACH_PX)[:2]
    r2 = dx * dx + dy * dy
    order = np.flatnonzero(r2 <= VOID_REACH_PX * VOID_REACH_PX)
    order = order[np.argsort(r2[order] > 2, kind="stable")]
    out = (dy[order], dx[order])
    for a in out:
        a.flags.writeable = False
    return out + (int(np.count_nonzero(r2 <= 2)),)


def _void_diameter_at(image: np.ndarray, level: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """At the pixels (ys, xs): the diameter (px) of the disc as large as the void there, from
    the pixels within :data:`VOID_REACH_PX` px darker than halfway between the surroundings'
    ``level`` (the large blur) and the darkest pixel within 1.5 px; at least 1 px."""
    dy, dx, n_core = _void_window()
    values = image.ravel()[_clamped_indices(image.shape, ys, xs, dy, dx)]
    darkest = values[:, :n_core].min(axis=1)
    half = 0.5 * (level[ys, xs] + darkest)
    area = np.count_nonzero(values < half[:, None], axis=1)
    return np.maximum(2.0 * np.sqrt(area / np.pi), 1.0)


def _grown(lumen: np.ndarray, margin_px: int) -> np.ndarray:
    if margin_px <= 0:
        return lumen
    side = 2 * margin_px + 1
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (side, side))
    return cv2.dilate(lumen.view(np.uint8), disc).view(bool)


def _spot_like(around: np.ndarray, max_ratio: float) -> np.ndarray:
    """Whether the Hessian at each centre of ``around`` (n, 3, 3) (finite differences, see
    :func:`~utmr.pipeline.markers._neighbourhoods`) has two negative eigenvalues with a ratio
    of at most ``max_ratio``: ``trace² / det < (max_ratio + 1)² / max_ratio``."""
    lines = around.reshape(-1, 9)[:, _CROSS]
    # [dxx, dyy]: both sides of each line minus twice its centre
    second = lines[:, :, 0] + lines[:, :, 2] - 2.0 * around[:, 1, 1:2].astype(np.float64)
    dxx, dyy = second[:, 0], second[:, 1]
    dxy = 0.25 * (around[:, 2, 2] - around[:, 2, 0] - around[:, 0, 2] + around[:, 0, 0])
    det = dxx * dyy - dxy * dxy
    trace = dxx + dyy
    return (det > 0) & (trace < 0) & (trace * trace * max_ratio < (max_ratio + 1.0) ** 2 * det)
