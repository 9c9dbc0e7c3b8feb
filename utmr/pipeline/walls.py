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
        """Index of the point nearest to the wall (in mm); None if no point has a finite distance."""
        d = np.asarray(self.distance_mm)
        finite = np.isfinite(d)
        return int(np.flatnonzero(finite)[np.argmin(d[finite])]) if finite.any() else None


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


_FEW_RAYS = 600
_FEW_RAYS_WINDOW_PX = 16.0
_SAFE_MARGIN_PX = 24


def _safe_start(mask_u8: np.ndarray, pts: np.ndarray, step: float) -> np.ndarray:
    """Per point, the number of a sample up to which every sample of every ray surely lies
    inside the lumen (all four pixels of its bilinear cell do). A sample at radius ``r`` reads
    pixels within ``r + 2.15`` px (Euclidean) of the point's pixel: 0.71 from the point to
    its pixel, 0.02 for remap's 1/32 px rounding, 1.42 across the cell. OpenCV's 3 x 3 chamfer
    distance ``d`` (DIST_L2, mask 3) of that pixel to the nearest background pixel is at most
    1.041 times the Euclidean one, so radii up to ``d / 1.041 - 2.15`` are safe. The distance
    is taken in the points' bounding box grown by :data:`_SAFE_MARGIN_PX`, everything beyond
    counted as background (as is outside the image): that can only make it smaller."""
    h, w = mask_u8.shape
    ij = np.floor(pts + 0.5).astype(np.intp)  # [column, row] of each point's pixel
    x0, y0 = (int(v) for v in np.maximum(ij.min(axis=0) - _SAFE_MARGIN_PX, 0))
    x1, y1 = (int(v) for v in np.minimum(ij.max(axis=0) + _SAFE_MARGIN_PX + 1, (w, h)))
    if x1 <= x0 or y1 <= y0:
        return np.zeros(len(pts), np.intp)
    box = cv2.copyMakeBorder(mask_u8[y0:y1, x0:x1], 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    dist = cv2.distanceTransform(box, cv2.DIST_L2, 3)
    # points outside the image land on the box's ring of background, distance 0
    ij = np.minimum(np.maximum(ij - (x0 - 1, y0 - 1), 0), (x1 - x0 + 1, y1 - y0 + 1))
    return (np.maximum(dist[ij[:, 1], ij[:, 0]] * (1.0 / 1.041) - 2.15, 0.0) // step).astype(np.intp)


def _crossing(r_in, r_out, v_in, v_out) -> np.ndarray:
    """Radius (px, float64) where the mask's 0.5 level lies between a sample at ``r_in``
    (value ``v_in``, inside) and the next at ``r_out`` (``v_out``, outside): linear."""
    vi = v_in.astype(np.float64)
    vo = v_out.astype(np.float64)
    return r_in + (vi - 127.5) / np.maximum(vi - vo, 1e-12) * (r_out - r_in)


@functools.lru_cache(maxsize=32)
def _ray_table(n_angles: int, row: float, col: float):
    """Ray directions (n_angles, 2) [dx, dy] (float64; angle ``i * 360 / n_angles`` degrees,
    counter-clockwise on screen from +x), mm per px along each, and dx, dy as float32 of shape
    (n_angles, 1). Cached; read-only."""
    angles = np.arange(n_angles) * (2.0 * np.pi / n_angles)
    dirs = np.column_stack([np.cos(angles), -np.sin(angles)])
    mm_per_px = np.hypot(dirs[:, 0] * col, dirs[:, 1] * row)
    dx, dy = dirs.T.astype(np.float32)[:, :, None]
    for a in (dirs, mm_per_px, dx, dy):
        a.setflags(write=False)
    return dirs, mm_per_px, dx, dy


def _windows(number: np.ndarray, step: np.float32, r_max: float, dx: np.ndarray, dy: np.ndarray):
    """Windows of samples ``number`` (int; (m, 1, s) per point, or (s,) the same for every
    point) on every ray: the samples' radii (float32 px, ``number * step`` capped at
    ``r_max``) and their offsets ``dx * radii``, ``dy * radii`` from the point ((m, n_angles,
    s), or (n_angles, s)); returned as (x offsets, y offsets, radii)."""
    radii = np.minimum(number.astype(np.float32) * step, np.float32(r_max))
    return dx * radii, dy * radii, radii


@functools.lru_cache(maxsize=32)
def _first_windows(n_angles: int, row: float, col: float, n: int, step_px: float, r_max: float, last: int):
    """:func:`_windows` of samples 0 .. n (capped at sample ``last``), the same for every point.
    Cached; read-only."""
    _, _, dx, dy = _ray_table(n_angles, row, col)
    tables = _windows(np.minimum(np.arange(n + 1), last), np.float32(step_px), r_max, dx, dy)
    for a in tables:
        a.setflags(write=False)
    return tables


def _window_samples(mask_u8: np.ndarray, q: np.ndarray, ox: np.ndarray, oy: np.ndarray) -> np.ndarray:
    """Samples (m, n_angles, s) of the mask on every ray of the points ``q`` ((2, m) float32
    [x, y] px) at the offsets ``ox``, ``oy`` of :func:`_windows`."""
    x = ox + q[0][:, None, None]
    y = oy + q[1][:, None, None]
    return _sample(mask_u8, x.reshape(1, -1), y.reshape(1, -1)).reshape(x.shape)


def _window_hits(v: np.ndarray, radii: np.ndarray):
    """Crossing radius (m, n_angles) px (float64, inf where none) on every ray within windows
    of samples ``v`` (:func:`_window_samples`) at ``radii`` (of :func:`_windows`); and (m,
    n_angles) bool, which rays cross."""
    m, n_angles, size = v.shape
    below = v < _LEVEL
    j = below.argmax(axis=2)  # the first sample outside, by (point, ray)
    at = j + np.arange(0, m * n_angles * size, size).reshape(m, n_angles)  # in v, flattened
    ar = j if radii.ndim == 1 else j + np.arange(0, m * size, size)[:, None]  # in radii, flattened
    v, radii = v.ravel(), radii.ravel()
    crossed = below.ravel()[at]
    return np.where(crossed, _crossing(radii[ar - 1], radii[ar], v[at - 1], v[at]), np.inf), crossed


def _beyond_windows(mask_u8, q, hit, end, limit, step, r_max, dx, dy) -> None:
    """Samples every ray without a crossing in ``hit`` ((m, n_angles) px, inf where none; filled
    in place) of the points ``q`` ((2, m) float32 px) from its last sample taken, ``end`` ((m,)
    int), up to sample ``limit`` ((m, n_angles))."""
    n_angles = hit.shape[1]
    more = np.flatnonzero((limit > end[:, None]) & np.isinf(hit))
    if not len(more):
        return
    pi, ai = np.divmod(more, n_angles)
    end = end[pi]
    count = limit.ravel()[more].astype(np.intp) - end + 1
    start = np.cumsum(count) - count
    radii = np.minimum((np.arange(int(count.sum())) - np.repeat(start - end, count)).astype(np.float32) * step,
                       np.float32(r_max))
    x = np.repeat(dx[ai, 0], count) * radii + np.repeat(q[0][pi], count)
    y = np.repeat(dy[ai, 0], count) * radii + np.repeat(q[1][pi], count)
    v = _sample(mask_u8, x.reshape(1, -1), y.reshape(1, -1)).reshape(-1)
    outside = np.flatnonzero(v < _LEVEL)
    if len(outside):
        j = outside[np.minimum(np.searchsorted(outside, start), len(outside) - 1)]
        got = (j >= start) & (j < start + count)
        j = j[got]
        hit.ravel()[more[got]] = _crossing(radii[j - 1], radii[j], v[j - 1], v[j])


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
    :func:`_safe_start`) are skipped; every ray is sampled over a window of ``window_px`` px
    beyond them, which usually holds the nearest crossings; then each ray without a crossing
    is sampled further only as far as it would have to cross to beat its point's best one.
    (With at most :data:`_FEW_RAYS` rays nothing is skipped, which would cost more than it
    saves, and the window is :data:`_FEW_RAYS_WINDOW_PX` px long.) The result is the same as
    sampling every ray from its point to ``max_radius_px``.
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
    # Windows: samples first .. first + n of every ray of every inner point, as (point, ray,
    # sample); points without a crossing on any ray go on with a window twice as long. With
    # few rays even for all points, the first window (from sample 0, the point itself, on
    # every ray) is taken for all of them and also tells which lie inside.
    few = max(int(np.ceil(max(window_px, _FEW_RAYS_WINDOW_PX) / step_px)), 1)
    first_windows = _first_windows(int(n_angles), row, col, few, float(step_px), r_max, last)
    if k * n_angles <= _FEW_RAYS:
        v = _window_samples(mask_u8, pxy, *first_windows[:2])
        inside = v[:, 0, 0] >= _LEVEL
    else:
        v = None
        inside = _sample(mask_u8, pxy[:1], pxy[1:])[0] >= _LEVEL
    every = inside.all()
    inner = slice(None) if every else np.flatnonzero(inside)
    q = pxy[:, inner]
    ni = q.shape[1]
    if ni * n_angles <= _FEW_RAYS:
        n = few
        if v is None:
            v = _window_samples(mask_u8, q, *first_windows[:2])
        elif not every:
            v = v[inner]
        hit, crossed = _window_hits(v, first_windows[2])
        end = np.full(ni, min(n, last))  # the number of the last sample taken on each point's rays
    else:
        n = max(int(np.ceil(window_px / step_px)), 1)
        first = _safe_start(mask_u8, pts[inner], step_px)
        ox, oy, radii = _windows(np.minimum(first[:, None, None] + np.arange(n + 1), last), step, r_max, dx, dy)
        hit, crossed = _window_hits(_window_samples(mask_u8, q, ox, oy), radii)
        end = np.minimum(first + n, last)
    todo = np.flatnonzero(~crossed.any(axis=1) & (end < last))
    while len(todo):
        n *= 2
        number = np.minimum(end[todo][:, None, None] + np.arange(n + 1), last)
        ox, oy, radii = _windows(number, step, r_max, dx, dy)
        hit[todo], crossed = _window_hits(_window_samples(mask_u8, q[:, todo], ox, oy), radii)
        end[todo] = number[:, 0, -1]
        todo = todo[~crossed.any(axis=1) & (end[todo] < last)]
    # Beyond the window, only as far as a crossing would have to be to beat the best one. That
    # sample number is largest for the largest best crossing over the smallest mm per px (float
    # division is monotonic), so nothing is sampled when even that is no farther than every end.
    near = (hit * mm_per_px).min(axis=1)
    if ni and float(near.max()) / float(mm_per_px.min()) / step_px > end.min():
        _beyond_windows(mask_u8, q, hit, end, np.minimum(np.ceil(near[:, None] / mm_per_px / step_px), last),
                        step, r_max, dx, dy)
    hit[np.isinf(hit)] = r_max
    best = np.argmin(hit * mm_per_px, axis=1)
    dist_in = hit[np.arange(len(best)), best]
    if every:
        dist_px, ray = dist_in, best
    else:
        dist_px, ray = np.zeros(k), np.full(k, -1, np.intp)
        dist_px[inner], ray[inner] = dist_in, best
    return WallDistance(
        distance_px=dist_px,
        distance_mm=dist_px * mm_per_px[ray],  # points outside: 0 (ray -1 takes any factor)
        wall_xy=pts + dist_px[:, None] * dirs[ray],
        ray_index=ray.astype(int),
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
