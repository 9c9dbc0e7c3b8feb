"""Stage 10: distance from points on the wire to the vessel wall.

Points are ``[x, y]`` in px (x = column, y = row, centre of the top-left pixel at (0, 0));
``spacing_mm`` is (row spacing, column spacing), so an offset ``(dx, dy)`` px is
``hypot(dx * col, dy * row)`` mm. ``mask`` is the vessel lumen, True inside; it should
include the marker voids (holes filled), or points on a marker would sit on a "wall".
Everything outside the image counts as wall.

What "distance" means at pixel level: the wall is the mask's edge, taken as the 0.5 level of
the bilinearly interpolated mask, i.e. halfway between the centre of the last lumen pixel and
the centre of the first background pixel. :func:`sparse_ray_distance` finds where each ray
crosses that level (linear interpolation between its two samples either side);
:func:`exact_wall_distance` takes the nearest background pixel centre from the Euclidean
distance transform and moves half a pixel back towards the point (``edge_offset_px``; 0 gives
the plain EDT value, the distance to the nearest background pixel centre). A point outside the
lumen has distance 0 and is its own wall point.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.ndimage import distance_transform_edt


@dataclass(frozen=True)
class WallDistance:
    """Wall distances of k points.

    ``distance_px`` (k,) and ``distance_mm`` (k,) the distance from each point to its wall
    point; ``wall_xy`` (k, 2) the wall point ``[x, y]`` in px; ``ray_index`` (k,) int the ray
    that found it (angle ``ray_index * 360 / n_angles`` degrees, counter-clockwise on screen
    from +x), -1 for the exact method and for points outside the lumen.
    """

    distance_px: np.ndarray
    distance_mm: np.ndarray
    wall_xy: np.ndarray
    ray_index: np.ndarray

    def min_index(self) -> int | None:
        """Index of the point nearest to the wall (in mm), None if there are no points."""
        return int(np.argmin(self.distance_mm)) if len(self.distance_mm) else None


def _check(mask, points_xy, spacing_mm):
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    pts = np.asarray(points_xy, np.float64).reshape(-1, 2)
    row, col = (float(v) for v in spacing_mm)
    if not (row > 0 and col > 0):
        raise ValueError(f"pixel spacing must be positive, got {spacing_mm}")
    return m.astype(bool, copy=False), pts, row, col


_MAX_MAP_SIDE = 32000  # cv2.remap needs map sides below 32767
_LEVEL = 128  # the 0.5 level of a 0 / 255 mask


def _sample(mask_u8: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``mask_u8`` (0 / 255) at float32 (x, y) of shape (s, n); 0 outside."""
    s, n = x.shape
    if s * n == 0:
        return np.zeros((s, n), np.uint8)
    if s > _MAX_MAP_SIDE:
        return np.concatenate(
            [_sample(mask_u8, x[i : i + _MAX_MAP_SIDE], y[i : i + _MAX_MAP_SIDE]) for i in range(0, s, _MAX_MAP_SIDE)]
        )
    if n > _MAX_MAP_SIDE:
        return np.concatenate(
            [_sample(mask_u8, x[:, i : i + _MAX_MAP_SIDE], y[:, i : i + _MAX_MAP_SIDE]) for i in range(0, n, _MAX_MAP_SIDE)],
            axis=1,
        )
    return cv2.remap(mask_u8, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _sample_rays(mask_u8: np.ndarray, px, py, dx, dy, radii: np.ndarray) -> np.ndarray:
    """Values (uint8, shape of ``radii``) of the mask at ``(px, py) + radii * (dx, dy)`` (all
    float32, broadcast against ``radii``). The samples go to ``cv2.remap`` as one long row:
    remap is slow on maps with short rows."""
    x = dx * radii + px
    y = dy * radii + py
    return _sample(mask_u8, x.reshape(1, -1), y.reshape(1, -1)).reshape(radii.shape)


_SAFE_MARGIN_PX = 16


def _safe_radius(mask_u8: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Per point, a radius (px, float32) within which every sample of every ray surely lies
    inside the lumen (all four pixels of its bilinear cell do): from the Chebyshev distance
    ``d`` of the point's pixel to the nearest background pixel (outside the image is
    background), a sample at radius ``r`` only reads pixels within ``r + 1.52`` px of that
    pixel (half a pixel to the point, the cell, remap's 1/32 px rounding), so ``d - 2``. The
    distance is taken in the points' bounding box grown by :data:`_SAFE_MARGIN_PX` with
    everything beyond it counted as background, which can only make it smaller (safer)."""
    h, w = mask_u8.shape
    ix = np.floor(pts[:, 0] + 0.5).astype(np.intp)
    iy = np.floor(pts[:, 1] + 0.5).astype(np.intp)
    x0, x1 = max(int(ix.min()) - _SAFE_MARGIN_PX, 0), min(int(ix.max()) + _SAFE_MARGIN_PX + 1, w)
    y0, y1 = max(int(iy.min()) - _SAFE_MARGIN_PX, 0), min(int(iy.max()) + _SAFE_MARGIN_PX + 1, h)
    if x1 <= x0 or y1 <= y0:
        return np.zeros(len(pts), np.float32)
    box = cv2.copyMakeBorder(mask_u8[y0:y1, x0:x1], 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    dist = cv2.distanceTransform(box, cv2.DIST_C, 3)
    col, row = ix - (x0 - 1), iy - (y0 - 1)
    bw = x1 - x0 + 2
    ok = (col >= 0) & (col < bw) & (row >= 0) & (row < y1 - y0 + 2)
    d = dist.ravel()[np.where(ok, row * bw + col, 0)]
    return np.where(ok, d - 2.0, 0.0).astype(np.float32)


@functools.lru_cache(maxsize=32)
def _ray_table(n_angles: int, row: float, col: float):
    """Ray directions (n_angles, 2) [dx, dy] (float64; angle ``i * 360 / n_angles`` degrees,
    counter-clockwise on screen from +x), mm per px along each, and dx, dy as float32.
    Cached; read-only."""
    angles = np.arange(n_angles) * (2.0 * np.pi / n_angles)
    dirs = np.column_stack([np.cos(angles), -np.sin(angles)])
    mm_per_px = np.hypot(dirs[:, 0] * col, dirs[:, 1] * row)
    dx, dy = dirs.T.astype(np.float32)
    for a in (dirs, mm_per_px, dx, dy):
        a.setflags(write=False)
    return dirs, mm_per_px, dx, dy


def sparse_ray_distance(
    mask: np.ndarray,
    points_xy,
    *,
    spacing_mm=(1.0, 1.0),
    n_angles: int = 12,
    max_radius_px: float | None = None,
    step_px: float = 0.5,
    window_px: float = 4.0,
) -> WallDistance:
    """Wall distance along ``n_angles`` rays per point (default 12: every 30 degrees).

    Each ray is sampled every ``step_px`` px outwards (at radii ``i * step_px``, bilinear on
    the mask as 0 / 255, ``cv2.remap``) until it crosses the mask's edge; the crossing is
    interpolated between the two samples either side of it. A point's distance is the shortest
    crossing in mm over its rays. Rays that reach ``max_radius_px`` (default: the image
    diagonal, where every ray has left the image) without a crossing count as hitting at
    ``max_radius_px``.

    Only the samples that can change the answer are taken, so the work follows the vessel's
    width, not the image's: samples that surely lie inside the lumen (see
    :func:`_safe_radius`) are skipped; every ray is sampled over a window of ``window_px`` px
    beyond them, which usually holds the nearest crossings; then each ray without a crossing
    is sampled further only as far as it would have to cross to beat its point's best one.
    The result is the same as sampling every ray from its point to ``max_radius_px``.
    """
    m, pts, row, col = _check(mask, points_xy, spacing_mm)
    if n_angles < 1 or step_px <= 0:
        raise ValueError(f"need n_angles >= 1 and step_px > 0, got {n_angles}, {step_px}")
    k = len(pts)
    h, w = m.shape
    r_max = float(np.hypot(h, w)) if max_radius_px is None else float(max_radius_px)
    step = np.float32(step_px)
    last = int(np.ceil(r_max / step_px))  # the number of the sample at r_max
    dirs, mm_per_px, dx, dy = _ray_table(int(n_angles), row, col)
    mask_u8 = m.view(np.uint8) * np.uint8(255)
    pxy = pts.T.astype(np.float32)
    px, py = pxy
    inside = _sample(mask_u8, pxy[:1], pxy[1:])[0] >= _LEVEL
    hit_r = np.full(k * n_angles, np.inf)  # by ray: point * n_angles + angle
    best_mm = np.where(inside, np.inf, 0.0)

    def record(ray, r_in, r_out, v_in, v_out) -> None:
        """Crossings of ``ray`` between samples at ``r_in`` (value ``v_in``, the last inside)
        and ``r_out`` (``v_out``, the first outside)."""
        vi = v_in.astype(np.float64)
        vo = v_out.astype(np.float64)
        rh = r_in + (vi - 127.5) / np.maximum(vi - vo, 1e-12) * (r_out - r_in)
        hit_r[ray] = rh
        pi, ai = np.divmod(ray, n_angles)
        np.minimum.at(best_mm, pi, rh * mm_per_px[ai])

    inner = np.flatnonzero(inside)
    if len(inner):
        # The window: sample numbers first .. first + n of every ray of every inner point.
        n = max(int(np.ceil(window_px / step_px)), 1)
        first = np.floor(np.maximum(_safe_radius(mask_u8, pts[inner]), 0.0) / step).astype(np.intp)
        pi = np.repeat(inner, n_angles)
        ray = np.arange(len(pi)) % n_angles + pi * n_angles
        ai = ray - pi * n_angles
        number = np.minimum(np.repeat(first, n_angles)[:, None] + np.arange(n + 1), last)
        radii = np.minimum(number.astype(np.float32) * step, np.float32(r_max))
        v = _sample_rays(mask_u8, px[pi][:, None], py[pi][:, None], dx[ai][:, None], dy[ai][:, None], radii)
        below = v < _LEVEL
        at = np.arange(0, below.size, n + 1) + below.argmax(axis=1)
        hit = below.ravel()[at]
        j = at[hit]
        radii, v = radii.ravel(), v.ravel()
        record(ray[hit], radii[j - 1], radii[j], v[j - 1], v[j])
        # Beyond the window, only as far as a crossing would have to be to beat the best one.
        end = number[:, -1]
        limit = np.minimum(np.ceil(best_mm[pi] / mm_per_px[ai] / step_px), last)
        more = np.flatnonzero((limit > end) & ~hit)
        if len(more):
            ray, end, pi, ai = ray[more], end[more], pi[more], ai[more]
            count = limit[more].astype(np.intp) - end + 1
            start = np.cumsum(count) - count
            number = np.arange(int(count.sum())) - np.repeat(start - end, count)
            radii = np.minimum(number.astype(np.float32) * step, np.float32(r_max))
            v = _sample_rays(mask_u8, np.repeat(px[pi], count), np.repeat(py[pi], count), np.repeat(dx[ai], count),
                             np.repeat(dy[ai], count), radii)
            outside = np.flatnonzero(v < _LEVEL)
            if len(outside):
                j = outside[np.minimum(np.searchsorted(outside, start), len(outside) - 1)]
                hit = (j >= start) & (j < start + count)
                j = j[hit]
                record(ray[hit], radii[j - 1], radii[j], v[j - 1], v[j])
    hit_r = hit_r.reshape(k, n_angles)
    hit_r[np.isinf(hit_r) & inside[:, None]] = r_max
    ray = np.argmin(hit_r * mm_per_px, axis=1) if k else np.zeros(0, np.intp)
    dist_px = np.where(inside, hit_r[np.arange(k), ray], 0.0) if k else np.zeros(0)
    return WallDistance(
        distance_px=dist_px,
        distance_mm=dist_px * mm_per_px[ray],
        wall_xy=pts + dist_px[:, None] * dirs[ray],
        ray_index=np.where(inside, ray, -1).astype(int),
    )


def exact_wall_distance(
    mask: np.ndarray, points_xy, *, spacing_mm=(1.0, 1.0), edge_offset_px: float = 0.5
) -> WallDistance:
    """Reference wall distance from ``scipy.ndimage.distance_transform_edt``.

    The EDT (``sampling=spacing_mm``, image surrounded by background) gives, for the pixel
    nearest to each point, its nearest background pixel centre in mm; the wall point is that
    centre moved ``edge_offset_px`` px back towards the point, and the distances are measured
    from the (sub-pixel) point to it. Slow (a full transform per call): a reference, not a
    stage.
    """
    m, pts, row, col = _check(mask, points_xy, spacing_mm)
    h, w = m.shape
    padded = np.pad(m, 1, constant_values=False)
    _, (iy, ix) = distance_transform_edt(padded, sampling=(row, col), return_indices=True)
    px = np.clip(np.floor(pts[:, 0] + 0.5).astype(np.intp), 0, w - 1)
    py = np.clip(np.floor(pts[:, 1] + 0.5).astype(np.intp), 0, h - 1)
    inside = m[py, px] & (pts[:, 0] > -0.5) & (pts[:, 0] < w - 0.5) & (pts[:, 1] > -0.5) & (pts[:, 1] < h - 0.5)
    centre = np.column_stack([ix[py + 1, px + 1] - 1.0, iy[py + 1, px + 1] - 1.0])
    vec = centre - pts
    length = np.hypot(vec[:, 0], vec[:, 1])
    keep = np.maximum(length - float(edge_offset_px), 0.0) / np.maximum(length, 1e-12)
    vec = np.where(inside[:, None], vec * keep[:, None], 0.0)
    return WallDistance(
        distance_px=np.hypot(vec[:, 0], vec[:, 1]),
        distance_mm=np.hypot(vec[:, 0] * col, vec[:, 1] * row),
        wall_xy=pts + vec,
        ray_index=np.full(len(pts), -1, int),
    )
