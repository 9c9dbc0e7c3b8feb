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
    if n <= _MAX_MAP_SIDE:
        return cv2.remap(mask_u8, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.concatenate(
        [_sample(mask_u8, x[:, i : i + _MAX_MAP_SIDE], y[:, i : i + _MAX_MAP_SIDE]) for i in range(0, n, _MAX_MAP_SIDE)],
        axis=1,
    )


def sparse_ray_distance(
    mask: np.ndarray,
    points_xy,
    *,
    spacing_mm=(1.0, 1.0),
    n_angles: int = 12,
    max_radius_px: float | None = None,
    step_px: float = 0.5,
    first_chunk_px: float = 16.0,
) -> WallDistance:
    """Wall distance along ``n_angles`` rays per point (default 12: every 30 degrees).

    Each ray is sampled every ``step_px`` px outwards (bilinear on the mask as 0 / 255,
    ``cv2.remap``, all points and rays at once) until it crosses the mask's edge; the crossing is
    interpolated between the two samples either side of it. A point's distance is the
    shortest crossing in mm over its rays. Radii are marched in chunks (the first
    ``first_chunk_px`` px long, each next one twice as long); a ray stops when it hits or
    once it is longer in mm than its point's best hit so far, so the work follows the
    vessel's width, not the image's. Rays that reach ``max_radius_px`` (default: the image
    diagonal, where every ray has left the image) without a crossing count as hitting at
    ``max_radius_px``.
    """
    m, pts, row, col = _check(mask, points_xy, spacing_mm)
    if n_angles < 1 or step_px <= 0:
        raise ValueError(f"need n_angles >= 1 and step_px > 0, got {n_angles}, {step_px}")
    k = len(pts)
    h, w = m.shape
    r_max = float(np.hypot(h, w)) if max_radius_px is None else float(max_radius_px)
    angles = np.arange(n_angles) * (2.0 * np.pi / n_angles)
    dirs = np.column_stack([np.cos(angles), -np.sin(angles)])
    mm_per_px = np.hypot(dirs[:, 0] * col, dirs[:, 1] * row)
    mask_u8 = m.view(np.uint8) * np.uint8(255)
    px = pts[:, 0].astype(np.float32)
    py = pts[:, 1].astype(np.float32)
    dx = dirs[:, 0].astype(np.float32)
    dy = dirs[:, 1].astype(np.float32)

    hit_r = np.full((k, n_angles), np.inf)
    inside = _sample(mask_u8, px[None, :], py[None, :])[0] >= _LEVEL
    active = np.repeat(inside[:, None], n_angles, axis=1)
    best_mm = np.where(inside, np.inf, 0.0)
    r0 = 0.0
    chunk = min(max(float(first_chunk_px), step_px), (_MAX_MAP_SIDE - 2) * step_px)
    while r0 < r_max:
        pi, ai = np.nonzero(active)
        if len(pi) == 0:
            break
        reach = float((best_mm[pi] / mm_per_px[ai]).max())
        r1 = min(r0 + chunk, r_max, reach)
        radii = np.arange(r0, r1 + step_px, step_px, dtype=np.float32)
        radii[-1] = min(radii[-1], r_max)
        column = radii[:, None]
        v = _sample(mask_u8, column * dx[ai] + px[pi], column * dy[ai] + py[pi])  # (radii, rays)
        below = v < _LEVEL
        hit = np.flatnonzero(below.any(axis=0))
        j = below[:, hit].argmax(axis=0)
        vi = v[j - 1, hit].astype(np.float64)
        vo = v[j, hit].astype(np.float64)
        rh = radii[j - 1] + (vi - 127.5) / np.maximum(vi - vo, 1e-12) * (radii[j] - radii[j - 1])
        hp, ha = pi[hit], ai[hit]
        hit_r[hp, ha] = rh
        np.minimum.at(best_mm, hp, rh * mm_per_px[ha])
        active[hp, ha] = False
        r0 = float(radii[-1])
        active &= best_mm[:, None] > r0 * mm_per_px[None, :]
        chunk = min(2.0 * chunk, (_MAX_MAP_SIDE - 2) * step_px)
    hit_r[np.isinf(hit_r) & inside[:, None]] = r_max
    ray_mm = hit_r * mm_per_px[None, :]
    ray = np.argmin(ray_mm, axis=1) if k else np.zeros(0, np.intp)
    dist_px = hit_r[np.arange(k), ray] if k else np.zeros(0)
    dist_px = np.where(inside, dist_px, 0.0)
    wall = pts + dist_px[:, None] * dirs[ray]
    return WallDistance(
        distance_px=dist_px,
        distance_mm=dist_px * mm_per_px[ray] if k else np.zeros(0),
        wall_xy=wall,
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
