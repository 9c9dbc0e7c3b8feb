"""The vessel tree of the phantom: an abdominal aorta, its bifurcation into two iliac arteries and
short renal and mesenteric side branches, as a union of tubes in the coronal image plane.

Coordinates here are millimetres in the image plane with the origin at the centre of the
top-left native pixel: ``x_mm = x_px * col_spacing``, ``y_mm = y_px * row_spacing`` (y runs
head to feet, down the image). Depth ``z`` (mm) is perpendicular to the slice; the tubes are
centred on ``z = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.spatial import cKDTree

from utmr.phantom.config import PhantomConfig

FAR_MM = 1.0e3  # signed distance reported far from every tube


@dataclass(frozen=True)
class Tube:
    """One vessel: centreline samples ``xy`` (m, 2) mm and lumen radius ``radius`` (m,) mm."""

    name: str
    xy: np.ndarray
    radius: np.ndarray


def bezier(points: np.ndarray, step_mm: float = 0.25) -> np.ndarray:
    """Samples about ``step_mm`` apart (in arc length) along the Bezier curve of control ``points``."""
    control = np.asarray(points, dtype=float)
    t = np.linspace(0.0, 1.0, 2001)
    n = len(control) - 1
    basis = np.stack([comb(n, k) * t**k * (1 - t) ** (n - k) for k in range(n + 1)], axis=1)
    dense = basis @ control
    return resample(dense, step_mm)


def resample(xy: np.ndarray, step_mm: float) -> np.ndarray:
    """A polyline resampled at equal arc-length steps of about ``step_mm`` (end points kept)."""
    seg = np.hypot(*np.diff(xy, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(2, int(np.ceil(arc[-1] / step_mm)) + 1)
    s = np.linspace(0.0, arc[-1], n)
    return np.stack([np.interp(s, arc, xy[:, 0]), np.interp(s, arc, xy[:, 1])], axis=1)


class VesselTree:
    """A union of round tubes centred on the mid-plane ``z = 0``.

    :meth:`evaluate` gives, at in-plane points, ``q = max_i (R_i^2 - d_i^2) / (2 R_i)`` (mm,
    positive in the lumen, equal to the distance to the wall near it; ``d_i`` is the distance
    to tube ``i``'s centreline) and the half-depth of the lumen and of its outer wall.
    """

    def __init__(self, tubes: list[Tube], *, wall_mm: float):
        self.tubes = tuple(tubes)
        self.wall_mm = float(wall_mm)
        self._trees = [cKDTree(t.xy) for t in self.tubes]
        self._reach = [float(t.radius.max()) + self.wall_mm + 2.0 for t in self.tubes]

    def tube(self, name: str) -> Tube:
        return next(t for t in self.tubes if t.name == name)

    def evaluate(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, lumen half-depth, outer-wall half-depth)`` in mm at points ``(x, y)`` mm (broadcast)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        px, py = np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel()
        q = np.full(px.shape, -FAR_MM)
        depth = np.zeros(px.shape)
        outer = np.zeros(px.shape)
        for tube, tree, reach in zip(self.tubes, self._trees, self._reach):
            lo = tube.xy.min(axis=0) - reach
            hi = tube.xy.max(axis=0) + reach
            near = np.flatnonzero((px >= lo[0]) & (px <= hi[0]) & (py >= lo[1]) & (py <= hi[1]))
            if near.size == 0:
                continue
            dist, index = tree.query(np.stack([px[near], py[near]], axis=1), distance_upper_bound=reach)
            found = np.isfinite(dist)
            near, dist, r = near[found], dist[found], tube.radius[index[found]]
            square = r**2 - dist**2
            q[near] = np.maximum(q[near], square / (2.0 * r))
            depth[near] = np.maximum(depth[near], np.sqrt(np.clip(square, 0.0, None)))
            wall = (r + self.wall_mm) ** 2 - dist**2
            outer[near] = np.maximum(outer[near], np.sqrt(np.clip(wall, 0.0, None)))
        return q.reshape(shape), depth.reshape(shape), outer.reshape(shape)


def build_vessels(config: PhantomConfig, rng: np.random.Generator) -> VesselTree:
    """The aorta, iliac arteries and side branches laid out in the field of view (jittered by ``rng``)."""
    height, width = config.field_of_view_mm
    ra, ri = config.aorta_diameter_mm / 2.0, config.iliac_diameter_mm / 2.0
    xa = width * (0.5 + rng.uniform(-0.03, 0.03))
    yb = height * rng.uniform(0.50, 0.56)
    bend = rng.uniform(-5.0, 5.0, size=3)
    aorta_xy = bezier([[xa + bend[0], -25.0], [xa + bend[1], yb * 0.35], [xa + bend[2], yb * 0.7],
                       [xa, yb - 8.0]])
    aorta_r = np.linspace(ra, ra * 0.97, len(aorta_xy))
    tubes = [Tube("aorta", aorta_xy, aorta_r)]

    def aorta_x(y: float) -> float:
        return float(np.interp(y, aorta_xy[:, 1], aorta_xy[:, 0]))

    spread = min(0.30 * width, 50.0)
    length = height + 25.0 - yb
    for side, name in ((-1.0, "iliac_right"), (1.0, "iliac_left")):
        s = side * spread * rng.uniform(0.9, 1.1)
        xy = bezier([[aorta_x(yb - 22.0), yb - 22.0], [xa + 0.1 * s, yb + 0.15 * length],
                     [xa + 0.85 * s, yb + 0.45 * length], [xa + s, height + 25.0]])
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        flare = np.clip(1.0 - arc / 40.0, 0.0, None) ** 2  # the bifurcation widens into the aorta
        tubes.append(Tube(name, xy, ri * np.linspace(1.0, 0.97, len(xy)) + (0.93 * ra - ri) * flare))

    def branch(name: str, y0: float, side: float, angle_deg: float, length_mm: float, r: float) -> Tube:
        a = np.deg2rad(angle_deg)
        start = np.array([aorta_x(y0), y0])
        direction = np.array([side * np.cos(a), np.sin(a)])
        normal = np.array([-direction[1], direction[0]])
        curl = rng.uniform(-0.15, 0.15) * length_mm
        xy = bezier([start, start + 0.5 * length_mm * direction + curl * normal,
                     start + length_mm * direction + 0.5 * curl * normal])
        return Tube(name, xy, np.full(len(xy), r))

    rr = config.renal_diameter_mm / 2.0
    rm = config.mesenteric_diameter_mm / 2.0
    y_renal = height * rng.uniform(0.20, 0.24)
    mes_side = rng.choice([-1.0, 1.0])
    tubes += [
        branch("renal_right", y_renal + rng.uniform(2.0, 6.0), -1.0, rng.uniform(8, 20), ra + 22.0, rr),
        branch("renal_left", y_renal, 1.0, rng.uniform(8, 20), ra + 22.0, rr),
        branch("superior_mesenteric", height * rng.uniform(0.09, 0.12), mes_side, rng.uniform(30, 45),
               ra + 16.0, rm),
        branch("inferior_mesenteric", min(yb - 14.0, height * 0.42), -mes_side, rng.uniform(35, 50),
               ra + 12.0, 0.6 * rm),
    ]
    return VesselTree(tubes, wall_mm=config.wall_thickness_mm)


def slab_fraction(half_extent: np.ndarray, config: PhantomConfig) -> np.ndarray:
    """Fraction of the slice (thickness, offset from ``config``) filled by depths ``[-h, h]``."""
    lo = config.slice_offset_mm - config.slice_thickness_mm / 2.0
    hi = config.slice_offset_mm + config.slice_thickness_mm / 2.0
    overlap = np.clip(np.minimum(half_extent, hi) - np.maximum(-half_extent, lo), 0.0, None)
    return overlap / config.slice_thickness_mm


def hr_grid_mm(config: PhantomConfig) -> tuple[np.ndarray, np.ndarray]:
    """Millimetre coordinates ``(x (1, W), y (H, 1))`` of the high-resolution pixel centres.

    High-resolution index ``i`` is native pixel ``(i + 0.5) / f - 0.5`` for oversampling ``f``.
    """
    f = config.oversampling
    sy, sx = config.pixel_spacing_mm
    y = ((np.arange(config.rows * f) + 0.5) / f - 0.5) * sy
    x = ((np.arange(config.cols * f) + 0.5) / f - 0.5) * sx
    return x[None, :], y[:, None]


def native_grid_mm(config: PhantomConfig) -> tuple[np.ndarray, np.ndarray]:
    """Millimetre coordinates ``(x (1, cols), y (rows, 1))`` of the native pixel centres."""
    sy, sx = config.pixel_spacing_mm
    return (np.arange(config.cols) * sx)[None, :], (np.arange(config.rows) * sy)[:, None]


def smooth_field(shape: tuple[int, int], sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """Zero-mean, unit-standard-deviation Gaussian-filtered noise of ``shape``."""
    field = gaussian_filter(rng.standard_normal(shape), sigma_px, mode="wrap")
    return (field - field.mean()) / max(field.std(), 1e-12)


def coil_sensitivity(config: PhantomConfig, rng: np.random.Generator) -> np.ndarray:
    """A smooth receive-coil sensitivity on the native grid, mean 1, peak-to-peak ``coil_shading``."""
    x, y = native_grid_mm(config)
    height, width = config.field_of_view_mm
    field = np.zeros((config.rows, config.cols))
    for _ in range(3):
        cx, cy = rng.uniform(0.1, 0.9) * width, rng.uniform(0.15, 0.85) * height
        sigma = rng.uniform(0.35, 0.6) * height
        field += rng.uniform(0.5, 1.0) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sigma**2))
    field = (field - field.min()) / max(np.ptp(field), 1e-12)
    return 1.0 + config.coil_shading * (field - field.mean())


def upsample(image: np.ndarray, config: PhantomConfig) -> np.ndarray:
    """A smooth native-grid field interpolated onto the high-resolution grid (pixel centres aligned)."""
    f = config.oversampling
    size = (config.cols * f, config.rows * f)
    return cv2.resize(image.astype(np.float32), size, interpolation=cv2.INTER_CUBIC)


@dataclass(frozen=True)
class Anatomy:
    """The static scene: high-resolution signal (rescaled units, no wire), masks and wall points."""

    vessels: VesselTree
    signal_hr: np.ndarray  # (rows*f, cols*f) float32 magnitude
    lumen_mask: np.ndarray  # (rows, cols) bool, lumen at native pixel centres
    wall_points_mm: np.ndarray  # (p, 2) points on the lumen wall (x, y) mm, sub-pixel
    wall_tree: cKDTree

    def wall_distance_mm(self, xy_mm: np.ndarray) -> np.ndarray:
        """In-plane distance (mm) from points ``xy_mm`` (k, 2) to the nearest lumen wall point."""
        if len(xy_mm) == 0:
            return np.zeros(0)
        dist, _ = self.wall_tree.query(np.asarray(xy_mm, dtype=float))
        return dist


def _zero_crossings(s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Points (x, y) mm where ``s`` changes sign between grid neighbours, linearly interpolated."""
    points = []
    for axis in (0, 1):
        a = s[:-1, :] if axis == 0 else s[:, :-1]
        b = s[1:, :] if axis == 0 else s[:, 1:]
        rows, cols = np.nonzero((a < 0) != (b < 0))
        t = a[rows, cols] / (a[rows, cols] - b[rows, cols])
        if axis == 0:
            px = x[0, cols]
            py = y[rows, 0] + t * (y[rows + 1, 0] - y[rows, 0])
        else:
            px = x[0, cols] + t * (x[0, cols + 1] - x[0, cols])
            py = y[rows, 0]
        points.append(np.stack([px, py], axis=1))
    return np.concatenate(points)


def build_anatomy(config: PhantomConfig, rng: np.random.Generator) -> Anatomy:
    """Vessels, partial-volume signal through the slab, coil shading and lumen texture."""
    vessels = build_vessels(config, rng)
    x, y = hr_grid_mm(config)
    q, depth, outer_depth = vessels.evaluate(x, y)
    lumen = slab_fraction(depth, config)
    outer = slab_fraction(outer_depth, config)
    sy, sx = config.pixel_spacing_mm
    shape = (config.rows, config.cols)
    lumen_texture = 1.0 + config.texture * upsample(smooth_field(shape, 3.0 / sx, rng), config)
    background_texture = 1.0 + config.texture * upsample(smooth_field(shape, 6.0 / sx, rng), config)
    shading = upsample(coil_sensitivity(config, rng), config)
    signal = config.lumen_signal * shading * (
        lumen * lumen_texture + config.background_ratio * (1.0 - outer) * background_texture
    )
    nx, ny = native_grid_mm(config)
    q_native, _, _ = vessels.evaluate(nx, ny)
    wall_points = _zero_crossings(-q, np.broadcast_to(x, q.shape), np.broadcast_to(y, q.shape))
    return Anatomy(
        vessels=vessels,
        signal_hr=signal.astype(np.float32),
        lumen_mask=q_native > 0,
        wall_points_mm=wall_points,
        wall_tree=cKDTree(wall_points),
    )
