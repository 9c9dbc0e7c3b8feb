"""Stage 12: risk colours along the wire and the overlay image.

Points are ``[x, y]`` in px of the native matrix (x = column, y = row, centre of the top-left
pixel at (0, 0)). Colours are RGB uint8.

Colour ramp: a segment at or beyond ``safe_mm`` from the wall is :data:`GREEN`, at
``medium_mm`` :data:`YELLOW`, at or below ``danger_mm`` :data:`RED`, linear in between
(green to yellow from safe to medium, yellow to red from medium to danger). A segment's
distance is the smaller of its two end samples' distances.
"""

from __future__ import annotations

import cv2
import numpy as np

GREEN = (0, 200, 0)
YELLOW = (255, 210, 0)
RED = (230, 0, 0)
MARKER_RGB = (0, 200, 255)
CANDIDATE_RGB = (255, 0, 255)
TIP_RGB = (255, 255, 255)
BOX_RGB = (255, 160, 0)
MIN_RGB = (255, 80, 80)

_RAMP = np.ascontiguousarray(np.array([RED, YELLOW, GREEN], np.float64).T)
"""Per channel (rows R, G, B), its values at danger, medium and safe."""
_RAMP.setflags(write=False)
_SHIFT = 4
_ONE = 1 << _SHIFT


def risk_colors(distance_mm, *, safe_mm: float, medium_mm: float, danger_mm: float) -> np.ndarray:
    """RGB uint8 colour (k - 1, 3) of each segment between consecutive samples of ``distance_mm``
    (k,) mm, from the ramp in the module docstring. Needs ``danger_mm < medium_mm < safe_mm``
    and finite distances; raises ValueError otherwise."""
    if not danger_mm < medium_mm < safe_mm:
        raise ValueError(
            f"risk distances must satisfy danger < medium < safe, got danger {danger_mm} mm, "
            f"medium {medium_mm} mm, safe {safe_mm} mm"
        )
    d = np.asarray(distance_mm, np.float64).reshape(-1)
    if not np.isfinite(d).all():
        raise ValueError("wall distances must be finite")
    if len(d) < 2:
        return np.zeros((0, 3), np.uint8)
    seg = np.minimum(d[:-1], d[1:])
    levels = np.array([danger_mm, medium_mm, safe_mm], np.float64)
    ramps = np.empty((len(seg), 3))
    for c in range(3):
        ramps[:, c] = np.interp(seg, levels, _RAMP[c])
    # rounded half up: the values are in [0, 255], so the cast's truncation is the floor
    ramps += 0.5
    return ramps.astype(np.uint8)


def _fixed(xy: np.ndarray, scale: float) -> np.ndarray:
    """Native px -> cv2 fixed-point (shift 4) integer coordinates of the scaled image."""
    return np.round(((np.asarray(xy, np.float64) + 0.5) * scale - 0.5) * _ONE).astype(np.int32)


def _pt(fixed_xy) -> tuple[int, int]:
    return int(fixed_xy[0]), int(fixed_xy[1])


def _label(img, text, fixed_xy, dx, dy, color, scale):
    x, y = (int(v) >> _SHIFT for v in fixed_xy)
    cv2.putText(img, text, (x + dx, y + dy), cv2.FONT_HERSHEY_SIMPLEX, 0.35 * max(1, scale) ** 0.5,
                color, 1, cv2.LINE_AA)


def draw_overlay(
    image_u8: np.ndarray,
    *,
    spline_xy,
    segment_rgb,
    markers_xy,
    tip_xy=None,
    tip_box=None,
    min_point=None,
    min_label: str | None = None,
    angle_label: str | None = None,
    candidates_xy=None,
    min_wall_xy=None,
    scale: int = 1,
) -> np.ndarray:
    """The frame as RGB with the wire, markers and measurements drawn on it.

    ``image_u8`` (rows, cols) uint8 grey (or (rows, cols, 3) RGB); ``spline_xy`` (k, 2) px;
    ``segment_rgb`` (k - 1, 3) colours from :func:`risk_colors`; ``markers_xy`` (m, 2) px
    (circles); ``tip_xy`` (2,) (filled dot); ``tip_box`` ``(x0, y0, x1, y1)`` px (outer
    edges, rectangle); ``min_point`` (2,) the sample nearest to the wall (ring) and
    ``min_wall_xy`` (2,) its wall point (line to it); ``min_label`` text beside
    ``min_point``; ``angle_label`` text beside the tip box; ``candidates_xy`` (n, 2) small
    crosses. ``scale`` (whole number >= 1) enlarges the image by pixel replication before
    drawing so thin lines stay legible; coordinates are mapped so pixel centres stay
    centred. Lines are anti-aliased at 1/16 px precision. Returns (rows*scale, cols*scale, 3)
    uint8 RGB; the input is not modified.
    """
    img = np.asarray(image_u8)
    if img.dtype != np.uint8 or img.ndim not in (2, 3):
        raise ValueError(f"overlay needs a uint8 grey or RGB image, got {img.dtype} {img.shape}")
    s = int(scale)
    if s != scale or s < 1:
        raise ValueError(f"overlay scale must be a whole number >= 1, got {scale}")
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB) if img.ndim == 2 else img.copy()
    if s > 1:
        out = cv2.resize(out, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
    thick = max(1, s)
    spline = np.asarray(spline_xy, np.float64).reshape(-1, 2)
    colors = np.asarray(segment_rgb, np.uint8).reshape(-1, 3)
    if len(spline) >= 2 and len(colors) != len(spline) - 1:
        raise ValueError(f"{len(colors)} segment colours for {len(spline)} spline samples")
    pts = _fixed(spline, s)
    for a, b, c in zip(pts[:-1], pts[1:], colors.tolist()):
        cv2.line(out, _pt(a), _pt(b), c, thick, cv2.LINE_AA, _SHIFT)
    if candidates_xy is not None:
        arm = round(1.5 * s * _ONE)
        for x, y in _fixed(np.asarray(candidates_xy, np.float64).reshape(-1, 2), s).tolist():
            cv2.line(out, (x - arm, y), (x + arm, y), CANDIDATE_RGB, 1, cv2.LINE_AA, _SHIFT)
            cv2.line(out, (x, y - arm), (x, y + arm), CANDIDATE_RGB, 1, cv2.LINE_AA, _SHIFT)
    ring = round(2.5 * s * _ONE)
    for c in _fixed(np.asarray(markers_xy, np.float64).reshape(-1, 2), s):
        cv2.circle(out, _pt(c), ring, MARKER_RGB, 1, cv2.LINE_AA, _SHIFT)
    if tip_box is not None:
        x0, y0, x1, y1 = (float(v) for v in tip_box)
        a, b = _fixed(np.array([[x0, y0], [x1, y1]]), s)
        cv2.rectangle(out, _pt(a), _pt(b), BOX_RGB, 1, cv2.LINE_AA, _SHIFT)
        if angle_label:
            _label(out, angle_label, (b[0], a[1]), 3, 10, BOX_RGB, s)
    if tip_xy is not None:
        c = _fixed(np.asarray(tip_xy, np.float64).reshape(2), s)
        cv2.circle(out, _pt(c), round(1.5 * s * _ONE), TIP_RGB, -1, cv2.LINE_AA, _SHIFT)
    if min_point is not None:
        c = _fixed(np.asarray(min_point, np.float64).reshape(2), s)
        if min_wall_xy is not None:
            wall = _fixed(np.asarray(min_wall_xy, np.float64).reshape(2), s)
            cv2.line(out, _pt(c), _pt(wall), MIN_RGB, 1, cv2.LINE_AA, _SHIFT)
        cv2.circle(out, _pt(c), round(3.5 * s * _ONE), MIN_RGB, 1, cv2.LINE_AA, _SHIFT)
        if min_label:
            _label(out, min_label, c, 6, -6, MIN_RGB, s)
    return out
