"""Known-answer tests for stage 10 (utmr.pipeline.walls): sparse rays against the exact EDT and
against sampling every ray at every radius."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from utmr.pipeline.walls import exact_wall_distance, sparse_ray_distance

COS15 = np.cos(np.radians(15))


def grid(h, w):
    return np.mgrid[0:h, 0:w]


def disc_mask(h, w, cx, cy, r):
    yy, xx = grid(h, w)
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def test_straight_wall_is_exact():
    mask = np.zeros((100, 100), bool)
    mask[:, :50] = True  # edge halfway between columns 49 and 50, at x = 49.5
    pts = [[30.25, 50.0], [45.0, 20.0]]
    sparse = sparse_ray_distance(mask, pts)
    exact = exact_wall_distance(mask, pts)
    assert sparse.distance_px == pytest.approx([19.25, 4.5], abs=0.04)
    assert exact.distance_px == pytest.approx([19.25, 4.5], abs=1e-9)
    assert sparse.ray_index.tolist() == [0, 0]
    assert sparse.wall_xy[:, 0] == pytest.approx([49.5, 49.5], abs=0.04)
    assert exact.wall_xy[:, 0] == pytest.approx([49.5, 49.5], abs=1e-9)
    plain = exact_wall_distance(mask, pts, edge_offset_px=0.0)
    assert plain.distance_px == pytest.approx([19.75, 5.0], abs=1e-9)


def test_disc_centre_gives_the_radius_in_px_and_mm():
    r = 20.0
    mask = disc_mask(120, 120, 60.3, 55.2, r)
    for fn in (sparse_ray_distance, exact_wall_distance):
        got = fn(mask, [[60.3, 55.2]], spacing_mm=(0.5, 0.5))
        assert got.distance_px[0] == pytest.approx(r, abs=0.6)
        assert got.distance_mm[0] == pytest.approx(0.5 * got.distance_px[0])
        assert np.hypot(*(got.wall_xy[0] - [60.3, 55.2])) == pytest.approx(got.distance_px[0])


def test_image_border_is_wall_and_spacing_picks_the_ray_in_mm():
    mask = np.zeros((100, 100), bool)
    mask[30:70, :] = True  # band: top edge y = 29.5, bottom y = 69.5, sides are the image border
    pts = [[85.0, 50.0]]
    got = sparse_ray_distance(mask, pts, spacing_mm=(2.0, 1.0))
    # right border at x = 99.5: 14.5 px = 14.5 mm; the band's edges: 19.5 px = 39 mm
    assert got.ray_index.tolist() == [0]
    assert got.distance_mm[0] == pytest.approx(14.5, abs=0.05)
    assert got.wall_xy[0] == pytest.approx([99.5, 50.0], abs=0.05)
    exact = exact_wall_distance(mask, pts, spacing_mm=(2.0, 1.0))
    assert exact.distance_mm[0] == pytest.approx(14.5, abs=1e-9)
    # with square pixels the band's edge (19.5 px) loses to the border (14.5 px) too, but
    # with columns 3 mm wide the band edge is nearer in mm
    wide = sparse_ray_distance(mask, pts, spacing_mm=(1.0, 3.0))
    assert wide.distance_mm[0] == pytest.approx(19.5, abs=0.05)
    assert wide.ray_index[0] in (3, 9)


@pytest.mark.parametrize("spacing", [(1.0, 1.0), (0.9375, 0.9375)])
def test_sparse_is_bounded_by_exact_in_an_ellipse(spacing):
    yy, xx = grid(200, 300)
    a, b, cx, cy = 90.0, 35.0, 150.3, 100.6
    mask = ((xx - cx) / a) ** 2 + ((yy - cy) / b) ** 2 <= 1.0
    rng = np.random.default_rng(5)
    pts = rng.uniform([cx - a, cy - b], [cx + a, cy + b], (3000, 2))
    pts = pts[((pts[:, 0] - cx) / a) ** 2 + ((pts[:, 1] - cy) / b) ** 2 < 0.97][:600]
    sparse = sparse_ray_distance(mask, pts, spacing_mm=spacing)
    exact = exact_wall_distance(mask, pts, spacing_mm=spacing)
    s, e = sparse.distance_px, exact.distance_px
    assert np.all(s >= e - 0.5)
    assert np.all(s <= e / COS15 + 1.0)
    assert np.all(sparse.distance_mm >= exact.distance_mm - 0.5 * spacing[0])
    assert np.all(sparse.distance_mm <= exact.distance_mm / COS15 + spacing[0])
    assert np.median(np.abs(s - e)) < 0.5


def test_points_outside_and_max_radius():
    mask = np.zeros((60, 60), bool)
    mask[10:50, 10:50] = True
    got = sparse_ray_distance(mask, [[5.0, 5.0], [30.0, 30.0]], max_radius_px=6.0)
    assert got.distance_px.tolist() == [0.0, 6.0]
    assert got.ray_index[0] == -1
    assert got.wall_xy[0].tolist() == [5.0, 5.0]
    exact = exact_wall_distance(mask, [[5.0, 5.0], [70.0, 30.0]])
    assert exact.distance_px.tolist() == [0.0, 0.0]


def test_fewer_rays_and_no_points():
    mask = disc_mask(80, 80, 40.0, 40.0, 15.0)
    four = sparse_ray_distance(mask, [[40.0, 40.0]], n_angles=4)
    assert four.ray_index[0] in range(4)
    assert four.distance_px[0] == pytest.approx(15.0, abs=0.6)
    empty = sparse_ray_distance(mask, np.zeros((0, 2)))
    assert empty.distance_px.shape == (0,) and empty.wall_xy.shape == (0, 2)
    assert empty.min_index() is None
    assert exact_wall_distance(mask, np.zeros((0, 2))).distance_mm.shape == (0,)


def test_min_index_points_at_the_nearest_sample():
    mask = np.zeros((60, 100), bool)
    mask[10:50, :] = True
    pts = np.column_stack([np.linspace(20, 80, 7), np.linspace(30, 45, 7)])
    got = sparse_ray_distance(mask, pts)
    assert got.min_index() == 6
    unreached = replace(got, distance_mm=np.array([np.inf, 3.0, np.nan, 2.0, np.inf, 5.0, np.inf]))
    assert unreached.min_index() == 3  # points with no wall in reach do not count
    assert replace(got, distance_mm=np.full(7, np.inf)).min_index() is None


def test_many_points_go_through_in_blocks():
    mask = disc_mask(100, 100, 50.0, 50.0, 30.0)
    pts = np.random.default_rng(1).uniform(35, 65, (3000, 2))
    got = sparse_ray_distance(mask, pts)
    exact = exact_wall_distance(mask, pts)
    assert np.all(got.distance_px >= exact.distance_px - 0.5)
    assert np.all(got.distance_px <= exact.distance_px / COS15 + 1.0)


def every_sample(mask, pts, *, spacing_mm=(1.0, 1.0), n_angles=12, max_radius_px=None, step_px=0.5):
    """The definition of sparse_ray_distance: every ray sampled at every radius (no skipping)."""
    h, w = mask.shape
    r_max = float(np.hypot(h, w)) if max_radius_px is None else float(max_radius_px)
    radii = np.minimum(np.arange(int(np.ceil(r_max / step_px)) + 1).astype(np.float32) * np.float32(step_px),
                       np.float32(r_max))
    angles = np.arange(n_angles) * (2.0 * np.pi / n_angles)
    dirs = np.column_stack([np.cos(angles), -np.sin(angles)])
    mm = np.hypot(dirs[:, 0] * spacing_mm[1], dirs[:, 1] * spacing_mm[0])
    u8 = mask.astype(np.uint8) * np.uint8(255)
    out_px, out_ray = [], []
    for x, y in np.asarray(pts, np.float32):
        xs = dirs[:, :1].astype(np.float32) * radii + np.float32(x)
        ys = dirs[:, 1:].astype(np.float32) * radii + np.float32(y)
        v = cv2.remap(u8, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        if v[0, 0] < 128:
            out_px.append(0.0)
            out_ray.append(-1)
            continue
        hit = np.full(n_angles, r_max)
        for a in range(n_angles):
            below = np.flatnonzero(v[a] < 128)
            if len(below):
                j = below[0]
                vi, vo = float(v[a, j - 1]), float(v[a, j])
                gap = np.float64(radii[j] - radii[j - 1])  # float32 difference, then double
                hit[a] = np.float64(radii[j - 1]) + (vi - 127.5) / max(vi - vo, 1e-12) * gap
        best = int(np.argmin(hit * mm))
        out_px.append(hit[best])
        out_ray.append(best)
    return np.array(out_px), np.array(out_ray)


def band_mask(h, w, angle_deg, width):
    mask = np.zeros((h, w), np.uint8)
    c, s = np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))
    cx, cy = w / 2, h / 2
    cv2.line(mask, (int(cx - 400 * c), int(cy - 400 * s)), (int(cx + 400 * c), int(cy + 400 * s)), 1, width)
    return mask.astype(bool)


@pytest.mark.parametrize("mask, n_points, kwargs", [
    (band_mask(160, 200, 45, 25), 300, {}),  # diagonal walls: many points, skipping inside
    (band_mask(160, 200, 30, 41), 300, {"spacing_mm": (1.0, 2.0)}),
    (band_mask(160, 200, 0, 9), 300, {"max_radius_px": 20.0}),
    (disc_mask(160, 200, 100.3, 80.6, 70.0), 300, {"n_angles": 7, "step_px": 0.25}),
    (band_mask(160, 200, 70, 25), 12, {}),  # few points: nothing skipped
])
def test_skipped_samples_change_nothing(mask, n_points, kwargs):
    rng = np.random.default_rng(n_points)
    pts = rng.uniform([20, 20], [180, 140], (4 * n_points, 2))
    pts = np.vstack([pts[mask[np.rint(pts[:, 1]).astype(int), np.rint(pts[:, 0]).astype(int)]][:n_points - 2],
                     [[2.0, 3.0], [199.0, 0.0]]])  # and two points off the lumen or at the border
    got = sparse_ray_distance(mask, pts, **kwargs)
    ref_px, ref_ray = every_sample(mask, pts, **kwargs)
    assert np.array_equal(got.distance_px, ref_px)
    assert np.array_equal(got.ray_index, ref_ray)
