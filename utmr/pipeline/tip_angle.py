"""Stage 11: the angle between the wire's tip and the nearer vessel wall.

Points are ``[x, y]`` in px (x = column, y = row, centre of the top-left pixel at (0, 0)).
Angles are measured in pixel space (square pixels assumed).

Box: ``box_width_px`` x ``box_height_px``, centred on the tip and aligned to the image axes
(not to the wire), so the same box is drawn whatever the wire does. Inside it:

- wire direction: from the farthest spline sample of the run of samples inside the box that
  starts at the tip, to the tip sample (it points forwards, towards the tip);
- walls: the mask's edge pixels (lumen pixels with a background 4-neighbour; outside the
  image counts as background) inside the box, split by the side of the wire's line they lie
  on. "Left" and "right" are as seen on screen looking along the wire towards the tip. Each
  side with at least :data:`MIN_WALL_PIXELS` pixels gets a line from ``cv2.fitLine`` (L2);
- angle: between the wire direction and the wall line nearer to the tip, in degrees
  [0, 90] (the acute angle between the two lines).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

MIN_WALL_PIXELS = 3


@dataclass(frozen=True)
class TipAngle:
    """Tip angle and the geometry it came from.

    ``angle_deg`` angle between the wire and the nearer wall, degrees in [0, 90];
    ``wire_direction`` (2,) unit vector towards the tip; ``left_wall_direction`` /
    ``right_wall_direction`` (2,) unit vectors of the fitted wall lines, oriented like the
    wire (None where that side had too few edge pixels); ``box`` ``(x0, y0, x1, y1)`` in px
    (float, the box's outer edges); ``nearer`` "left" or "right", the wall the angle refers
    to; ``left_angle_deg`` / ``right_angle_deg`` each wall's angle (None without a line);
    ``left_wall_point`` / ``right_wall_point`` (2,) a point on each fitted line (None
    without a line); ``wire_start_xy`` (2,) the spline sample the direction starts from.
    """

    angle_deg: float
    wire_direction: np.ndarray
    left_wall_direction: np.ndarray | None
    right_wall_direction: np.ndarray | None
    box: tuple[float, float, float, float]
    nearer: str
    left_angle_deg: float | None
    right_angle_deg: float | None
    left_wall_point: np.ndarray | None
    right_wall_point: np.ndarray | None
    wire_start_xy: np.ndarray


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def _edge_pixels(mask: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """(n, 2) float32 [x, y] of lumen pixels with a background 4-neighbour in columns x0..x1-1,
    rows y0..y1-1, in raster order (row by row)."""
    h, w = mask.shape
    sy0, sy1 = max(y0 - 1, 0), min(y1 + 1, h)
    sx0, sx1 = max(x0 - 1, 0), min(x1 + 1, w)
    # the box and a ring of neighbours as 0 / 1, eroded by a cross (lumen with all four
    # neighbours lumen) with background beyond the image
    near = mask[sy0:sy1, sx0:sx1].view(np.uint8)
    eroded = cv2.erode(near, _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    r0, r1, c0, c1 = y0 - sy0, y1 - sy0, x0 - sx0, x1 - sx0
    # edge pixels: lumen minus its erosion (never negative: the cross holds its centre)
    found = cv2.findNonZero(near[r0:r1, c0:c1] - eroded[r0:r1, c0:c1])
    if found is None:
        return np.zeros((0, 2), np.float32)
    return np.add(found.reshape(-1, 2), (x0, y0), dtype=np.float32)


def _fit(points: np.ndarray, wire_dir: tuple[float, float]):
    """(unit direction oriented like the wire, point on the line, angle to the wire in
    degrees) of the L2 line through ``points``, or three Nones with too few points."""
    if len(points) < MIN_WALL_PIXELS:
        return None, None, None
    vx, vy, px, py = cv2.fitLine(points, cv2.DIST_L2, 0, 0.01, 0.01).ravel().tolist()
    norm = math.hypot(vx, vy)
    vx, vy = vx / norm, vy / norm
    dot = vx * wire_dir[0] + vy * wire_dir[1]
    if dot < 0:
        vx, vy, dot = -vx, -vy, -dot
    angle = math.degrees(math.acos(min(dot, 1.0)))
    return np.array([vx, vy]), np.array([px, py]), angle


def _run_end(points: list, start: int, step: int, box: tuple[float, float, float, float]) -> int:
    """The index of the last of ``points`` (list of [x, y] px) inside ``box`` ``(x0, y0, x1,
    y1)`` px (edges included) on the way from ``start`` (inside) by ``step`` (1: forwards,
    -1: backwards) before the first one outside."""
    x0, y0, x1, y1 = box
    end = start
    following = points[start + 1:] if step > 0 else points[:start][::-1]
    for x, y in following:
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            break
        end += step
    return end


def tip_angle(mask: np.ndarray, spline_xy, tip_xy, *, box_width_px: float, box_height_px: float) -> TipAngle:
    """Angle between the wire near its tip and the nearer vessel wall (see module docstring).

    ``mask`` (rows, cols) bool lumen; ``spline_xy`` (k, 2) spline samples in px (from the tip,
    as :class:`utmr.pipeline.wire.Wire` gives them; the sample nearest ``tip_xy`` is taken as
    the tip sample either way); ``tip_xy`` (2,) px; box sides in px.

    Raises ValueError when the box holds fewer than two spline samples or no wall line.
    """
    m = np.asarray(mask, bool)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    if not (box_width_px > 0 and box_height_px > 0):
        raise ValueError(f"tip box sides must be positive, got {box_width_px} x {box_height_px} px")
    spline = np.asarray(spline_xy, np.float64).reshape(-1, 2)
    tip = np.asarray(tip_xy, np.float64).reshape(2)
    tx, ty = tip.tolist()
    half_w, half_h = 0.5 * float(box_width_px), 0.5 * float(box_height_px)
    bx0, bx1, by0, by1 = tx - half_w, tx + half_w, ty - half_h, ty + half_h
    box = (bx0, by0, bx1, by1)
    if len(spline) < 2:
        raise ValueError("fewer than two spline samples")
    points = spline.tolist()
    start = int(np.hypot(spline[:, 0] - tx, spline[:, 1] - ty).argmin())
    sx, sy = points[start]
    if not (box[0] <= sx <= box[2] and box[1] <= sy <= box[3]):
        raise ValueError("the tip's spline sample is outside the tip box")
    # the run of samples inside the box through the tip sample, forwards and backwards
    end_fwd = _run_end(points, start, 1, box)
    end_back = _run_end(points, start, -1, box)
    far = end_fwd if end_fwd - start >= start - end_back else end_back
    if far == start:
        raise ValueError("fewer than two spline samples inside the tip box; make the box larger")
    wx, wy = sx - points[far][0], sy - points[far][1]
    norm = math.hypot(wx, wy)
    if norm == 0.0:
        raise ValueError("the spline samples inside the tip box all lie on one point: no wire direction")
    wire_dir = (wx / norm, wy / norm)

    h, w = m.shape
    ix0, iy0 = max(math.ceil(bx0), 0), max(math.ceil(by0), 0)
    ix1, iy1 = min(math.floor(bx1) + 1, w), min(math.floor(by1) + 1, h)
    edges = _edge_pixels(m, ix0, iy0, ix1, iy1) if ix1 > ix0 and iy1 > iy0 else np.zeros((0, 2), np.float32)
    # the side of the wire's line: wx (y - sy) - wy (x - sx), float32 (both products, then their difference)
    rel = edges - np.array([sx, sy], np.float32)
    rel *= np.array([wire_dir[1], wire_dir[0]], np.float32)
    cross = rel[:, 1] - rel[:, 0]
    left_dir, left_pt, left_angle = _fit(edges.compress(cross < 0, axis=0), wire_dir)
    right_dir, right_pt, right_angle = _fit(edges.compress(cross > 0, axis=0), wire_dir)
    if left_dir is None and right_dir is None:
        raise ValueError("no vessel wall inside the tip box")

    def gap(direction, point) -> float:
        if direction is None:
            return math.inf
        (dx, dy), (px, py) = direction.tolist(), point.tolist()
        return abs(dx * (ty - py) - dy * (tx - px))

    nearer = "left" if gap(left_dir, left_pt) <= gap(right_dir, right_pt) else "right"
    return TipAngle(
        angle_deg=left_angle if nearer == "left" else right_angle,
        wire_direction=np.array(wire_dir),
        left_wall_direction=left_dir,
        right_wall_direction=right_dir,
        box=box,
        nearer=nearer,
        left_angle_deg=left_angle,
        right_angle_deg=right_angle,
        left_wall_point=left_pt,
        right_wall_point=right_pt,
        wire_start_xy=spline[far].copy(),
    )
