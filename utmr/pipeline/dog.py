"""Marker candidates from local contrast: minima of a difference of Gaussians (DoG).

A marker is a small dark void in the bright lumen. ``blur(sigma_large) - blur(sigma_small)`` is
positive where a spot is darker than its surroundings, whatever the lumen's brightness there,
so one fixed threshold on it finds faint voids in an uneven lumen that global gray-level
thresholds (:func:`~utmr.pipeline.markers.detect_blobs`) miss.

Conventions as in :mod:`.markers`: a point is ``[x, y]`` in px (x = column, y = row), the
centre of the top-left pixel is ``(0.0, 0.0)``; ``roi`` is ``(x0, y0, x1, y1)``, end excluded.
"""

from __future__ import annotations

import cv2
import numpy as np

from utmr.pipeline.markers import Candidates, _clip_roi, _parabolic_offsets

DOG_SOURCE = -2
"""``Candidates.source`` value of a candidate found by :func:`detect_dog`."""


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
) -> Candidates:
    """Dark spots as local maxima of ``blur_large - blur_small`` (Gaussian blurs of ``image``).

    ``image`` (rows, cols), any numeric type (taken as float32 gray levels); ``sigma_small_px``
    < ``sigma_large_px`` Gaussian standard deviations in px; ``threshold`` the least DoG
    response in gray levels; ``min_separation_px`` (>= 1) the half-side in px of the square in
    which a peak must be the largest (a plateau of touching equal peaks gives one candidate).
    ``max_elongation`` (>= 1) is the largest ratio of the response's two principal curvatures
    at a peak (from its 3 x 3 neighbourhood, as in Lowe's edge-response test): a spot has about
    1, a ridge along a dark line such as the rim of a wall much more, and is dropped.
    ``roi`` limits where centres may lie (the blurs see it grown by ``3 * sigma_large_px``);
    ``mask`` (rows, cols) bool, when given, drops candidates whose nearest pixel is outside it.

    Centres are refined to sub-pixel by a parabola through each peak and its neighbours along x
    and y. The score is the response relative to the surroundings' level
    (``response / blur_large``, clipped to [0, 1]); the size is ``2 * sqrt(2) * sigma_small_px``
    (the diameter of a disc the small blur matches), in px.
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
    m = None
    if mask is not None:
        m = np.asarray(mask, bool)
        if m.shape != img.shape:
            raise ValueError(f"mask shape {m.shape} differs from image shape {img.shape}")
    x0, y0, x1, y1 = _clip_roi(roi, img.shape)
    if x1 <= x0 or y1 <= y0:
        return Candidates.empty()
    pad = int(np.ceil(3.0 * sigma_large_px)) + 1
    cx0, cy0 = max(x0 - pad, 0), max(y0 - pad, 0)
    cx1, cy1 = min(x1 + pad, img.shape[1]), min(y1 + pad, img.shape[0])
    crop = img[cy0:cy1, cx0:cx1].astype(np.float32)
    large = cv2.GaussianBlur(crop, (0, 0), float(sigma_large_px), borderType=cv2.BORDER_REPLICATE)
    response = large - cv2.GaussianBlur(crop, (0, 0), float(sigma_small_px), borderType=cv2.BORDER_REPLICATE)
    side = 2 * int(min_separation_px) + 1
    peaks = (response >= cv2.dilate(response, np.ones((side, side), np.uint8))) & (response >= threshold)
    # only peaks whose pixel lies in the ROI
    inner = np.zeros_like(peaks)
    inner[y0 - cy0:y1 - cy0, x0 - cx0:x1 - cx0] = True
    peaks &= inner
    flat = np.flatnonzero(peaks)
    if flat.size == 0:
        return Candidates.empty()
    # a plateau of equal responses gives one candidate: the first pixel of each 8-connected group
    _, labels = cv2.connectedComponents(peaks.view(np.uint8), connectivity=8)
    flat = flat[np.unique(labels.ravel()[flat], return_index=True)[1]]
    ys, xs = np.divmod(flat, response.shape[1])
    if float(max_elongation) < 1.0:
        raise ValueError(f"max_elongation must be at least 1, got {max_elongation}")
    ys, xs = _spot_like(response, ys, xs, float(max_elongation))
    if m is not None:
        inside = m[ys + cy0, xs + cx0]
        ys, xs = ys[inside], xs[inside]
        if ys.size == 0:
            return Candidates.empty()
    dx, dy = _parabolic_offsets(response, ys, xs)
    xy = np.column_stack([cx0 + xs + dx, cy0 + ys + dy]).astype(np.float64)
    value = response[ys, xs].astype(np.float64)
    score = np.clip(value / np.maximum(large[ys, xs].astype(np.float64), 1.0), 0.0, 1.0)
    n = len(value)
    return Candidates(
        xy=xy, score=score, source=np.full(n, DOG_SOURCE, int),
        size_px=np.full(n, 2.0 * np.sqrt(2.0) * float(sigma_small_px)),
    )


def _spot_like(r: np.ndarray, ys: np.ndarray, xs: np.ndarray, max_ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """The peaks (ys, xs) of ``r`` whose Hessian (finite differences, edge pixels replicated)
    has two negative eigenvalues with a ratio of at most ``max_ratio``:
    ``trace² / det < (max_ratio + 1)² / max_ratio``."""
    h, w = r.shape
    xl, xr = np.maximum(xs - 1, 0), np.minimum(xs + 1, w - 1)
    yl, yr = np.maximum(ys - 1, 0), np.minimum(ys + 1, h - 1)
    c = r[ys, xs].astype(np.float64)
    dxx = r[ys, xl] + r[ys, xr] - 2.0 * c
    dyy = r[yl, xs] + r[yr, xs] - 2.0 * c
    dxy = 0.25 * (r[yr, xr] - r[yr, xl] - r[yl, xr] + r[yl, xl])
    det = dxx * dyy - dxy * dxy
    trace = dxx + dyy
    keep = (det > 0) & (trace < 0) & (trace * trace * max_ratio < (max_ratio + 1.0) ** 2 * det)
    return ys[keep], xs[keep]
