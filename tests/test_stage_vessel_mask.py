"""Stage 5, vessel mask: flood fill of a ring, refusals, holes, automatic seed, masked image."""

import cv2
import numpy as np
import pytest

from utmr.pipeline.vessel_mask import (MaskError, _closed, _closed_small, _grown_box, _label_type, _running_plan,
                                      apply_mask, auto_seed, fill_holes, flood_fill_mask)


def _ring(shape=(80, 100), center=(50, 40), radius=20):
    image = np.zeros(shape, np.uint8)
    cv2.circle(image, center, radius, 255, 1)
    return image


def test_seed_inside_a_ring_gives_the_disc():
    mask = flood_fill_mask(_ring(), (50, 40))
    assert mask.dtype == bool
    yy, xx = np.mgrid[:80, :100]
    r = np.hypot(xx - 50, yy - 40)
    assert mask[r < 19].all() and not mask[r > 21].any()
    assert np.pi * 19**2 < mask.sum() < np.pi * 20**2


def test_seed_outside_any_contour_is_reported():
    with pytest.raises(MaskError, match="reaches all four frame borders"):
        flood_fill_mask(_ring(), (5, 5))


def test_open_contour_that_floods_the_frame_is_reported():
    ring = _ring()
    ring[38:43, 65:75] = 0
    with pytest.raises(MaskError, match="four frame borders"):
        flood_fill_mask(ring, (50, 40))


def test_fill_over_the_area_limit_is_reported():
    image = np.zeros((50, 50), np.uint8)
    image[:, 45] = 255
    with pytest.raises(MaskError, match="floods 90 % of the frame \\(limit 50 %\\)"):
        flood_fill_mask(image, (10, 10), max_area_fraction=0.5)


def test_area_limit_of_a_window_is_a_fraction_of_its_frame():
    image = np.zeros((50, 50), np.uint8)
    image[:, 45] = 255  # the fill: 2250 px, 90 % of the window, 22.5 % of a 100 x 100 frame
    assert flood_fill_mask(image, (10, 10), max_area_fraction=0.5, frame_area_px=100 * 100).sum() == 2250
    with pytest.raises(MaskError, match="floods 22 % of the frame \\(limit 20 %\\)"):
        flood_fill_mask(image, (10, 10), max_area_fraction=0.2, frame_area_px=100 * 100)


def test_too_small_seed_on_contour_and_outside_frame_are_reported():
    with pytest.raises(MaskError, match="has only"):
        flood_fill_mask(_ring(radius=2), (50, 40), min_area_px=50)
    with pytest.raises(MaskError, match="lies on the contour"):
        flood_fill_mask(_ring(), (70, 40))
    with pytest.raises(MaskError, match="outside the 100 x 80 frame"):
        flood_fill_mask(_ring(), (100.6, 10))


def test_holes_inside_the_lumen_are_filled():
    image = _ring()
    cv2.circle(image, (45, 40), 3, 255, 1)
    filled = flood_fill_mask(image, (55, 40))
    assert filled[40, 45] and filled[40, 48]
    raw = flood_fill_mask(image, (55, 40), holes=False)
    assert not raw[40, 45] and not raw[40, 48]
    assert np.array_equal(fill_holes(raw), filled)


def test_a_vessel_touching_two_borders_is_accepted():
    image = np.zeros((60, 60), np.uint8)
    image[:, 20] = 255
    image[:, 35] = 255
    mask = flood_fill_mask(image, (28, 30))
    assert mask[:, 21:35].all() and mask.sum() == 60 * 14


def test_eight_connectivity_leaks_through_a_diagonal_contour():
    image = np.zeros((40, 40), np.uint8)
    cv2.line(image, (0, 39), (39, 0), 255, 1)
    cv2.rectangle(image, (0, 0), (39, 39), 255, 1)
    assert flood_fill_mask(image, (5, 5), connectivity=4).sum() < 40 * 40 / 2
    with pytest.raises(MaskError):
        flood_fill_mask(image, (5, 5), connectivity=8, max_area_fraction=0.6)


def test_region_growing_on_a_gray_image():
    image = np.full((40, 40), 30, np.uint8)
    image[10:30, 10:30] = 180
    image[15, 15] = 170
    mask = flood_fill_mask(image, (20, 20), edge_map=False, tolerance=15)
    assert mask.sum() == 400 and mask[15, 15]
    assert flood_fill_mask(image, (20, 20), edge_map=False, tolerance=5, holes=False).sum() == 399


def test_auto_seed_is_the_centre_of_the_widest_bright_region():
    image = np.full((80, 120), 20, np.uint8)
    cv2.rectangle(image, (10, 10), (20, 70), 200, -1)
    cv2.circle(image, (80, 40), 15, 200, -1)
    assert auto_seed(image) == (80.0, 40.0)
    contour = np.zeros_like(image)
    contour[40, :] = 255
    x, y = auto_seed(image, contour)
    assert x == 80.0 and y != 40.0 and contour[int(y), int(x)] == 0
    with pytest.raises(MaskError, match="no bright pixel"):
        auto_seed(np.zeros((10, 10), np.uint8), threshold=5)


def test_apply_mask_zero_and_mean_outside():
    image = np.arange(16, dtype=np.uint8).reshape(4, 4)
    mask = np.zeros((4, 4), bool)
    mask[1:3, 1:3] = True
    zero = apply_mask(image, mask)
    assert np.array_equal(zero[mask], image[mask]) and not zero[~mask].any()
    mean = apply_mask(image, mask, outside="mean")
    assert np.all(mean[~mask] == round(image[mask].mean()))


def test_closing_takes_in_a_notch_at_the_wall():
    shape = np.zeros((60, 60), np.uint8)
    cv2.rectangle(shape, (11, 11), (49, 49), 1, -1)
    cv2.circle(shape, (30, 11), 3, 0, -1)
    contour = cv2.dilate(shape, np.ones((3, 3), np.uint8)) - shape
    contour *= 255
    notched = flood_fill_mask(contour, (30, 30))
    assert np.array_equal(notched, shape.astype(bool))
    closed = flood_fill_mask(contour, (30, 30), close_px=9)
    assert not notched[13, 28:33].any() and closed[13, 27:34].all()
    assert (closed >= notched).all() and not closed[:11].any()


def test_apply_mask_edge_fill_is_the_rim_median():
    image = np.full((9, 9), 200, np.uint8)
    image[2:7, 2:7] = 120
    image[3:6, 3:6] = 180
    mask = np.zeros((9, 9), bool)
    mask[2:7, 2:7] = True
    out = apply_mask(image, mask, outside="edge")
    assert np.all(out[~mask] == 120) and np.array_equal(out[mask], image[mask])
    with pytest.raises(ValueError, match="outside must be one of"):
        apply_mask(image, mask, outside="nearest")


@pytest.mark.parametrize("size", [3, 9, 15])
def test_closing_on_the_bounding_box_equals_closing_the_whole_frame(size):
    rng = np.random.default_rng(size)
    region = np.zeros((70, 90), np.uint8)
    region[0:40, 30:50] = 1
    region[rng.integers(0, 70, 40), rng.integers(20, 60, 40)] = 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    # what flood_fill_mask does: close the region's bounding box grown by the kernel size
    x0, y0, x1, y1 = _grown_box(cv2.boundingRect(region), size, region.shape)
    closed = np.zeros_like(region)
    closed[y0:y1, x0:x1] = _closed(region[y0:y1, x0:x1], size)
    assert np.array_equal(closed, cv2.morphologyEx(region, cv2.MORPH_CLOSE, kernel))



@pytest.mark.parametrize("size", [1, 2, 5, 8, 21, 27])
def test_closing_by_kernel_rows_equals_opencv_closing(size):
    # the closing is computed from the ellipse's rows (odd sizes) or by OpenCV (even sizes):
    # the same pixels as cv2.morphologyEx with OpenCV's default border, on random boxes
    rng = np.random.default_rng(100 + size)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    for _ in range(20):
        rows, cols = (int(v) for v in rng.integers(1, 60, 2))
        box = (rng.random((rows, cols)) < rng.uniform(0.02, 0.5)).astype(np.uint8)
        assert np.array_equal(_closed(box, size), cv2.morphologyEx(box, cv2.MORPH_CLOSE, kernel))

def test_running_plan_reaches_every_half_width_by_shifts_no_wider_than_the_window():
    # the 21 px ellipse's half-widths 0, 4, 6, 7, 8, 9, 10: 1 from the box, doubled to 2 and 4, then up
    assert _running_plan((0, 4, 6, 7, 8, 9, 9, 10, 10, 10)) == ((1, 1), (2, 1), (4, 2), (6, 2), (7, 1), (8, 1),
                                                                 (9, 1), (10, 1))
    assert _running_plan((0, 0)) == ()


def test_label_type_is_16_bit_while_every_part_label_fits():
    assert _label_type((192, 132)) == cv2.CV_16U
    assert _label_type((510, 512)) == cv2.CV_16U  # 255 x 256 = 65280 blocks
    assert _label_type((510, 514)) == cv2.CV_32S  # 255 x 257 = 65535: OpenCV needs fewer labels
    assert _label_type((512, 512)) == cv2.CV_32S


def test_closing_survives_a_part_in_every_2_x_2_block():
    # the most parts a box can hold: one isolated added pixel per 2 x 2 block (65535 here)
    box = np.ones((510, 514), np.uint8)
    box[::2, ::2] = 0
    assert np.array_equal(_closed_small(box, 3, 10), np.ones_like(box))


def test_closing_drops_many_large_added_parts_at_once():
    box = np.ones((60, 90), np.uint8)
    box[2:-2:4, 2:-2:4] = 0  # 2-pixel holes: 308 parts too large for a limit of 1 px
    box[2:-2:4, 3:-2:4] = 0
    box[40, 40] = 0  # and one small hole, kept
    closed = _closed_small(box, 3, 1)
    expected = box.copy()
    expected[40, 40] = 1
    assert np.array_equal(closed, expected)


@pytest.mark.parametrize("max_area", [1, 3, 40])
def test_closing_keeps_only_small_added_parts(max_area):
    rng = np.random.default_rng(7 + max_area)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))
    for _ in range(20):
        box = (rng.random((int(rng.integers(5, 60)), int(rng.integers(5, 60)))) < 0.1).astype(np.uint8)
        added = cv2.morphologyEx(box, cv2.MORPH_CLOSE, kernel) & (1 - box)
        n, labels = cv2.connectedComponents(added, connectivity=8)
        small = (np.bincount(labels.ravel(), minlength=n) <= max_area).astype(np.uint8)
        small[0] = 0
        assert np.array_equal(_closed_small(box, 9, max_area), box | small[labels])


def test_apply_mask_edge_fill_of_an_even_rim_is_the_lower_middle_mean():
    image = np.full((6, 6), 250, np.uint8)
    mask = np.zeros((6, 6), bool)
    mask[1:5, 1:5] = True  # rim: the 12 outer pixels of the 4 x 4 square, interior 2 x 2
    rim_values = np.array([10, 10, 10, 10, 10, 101, 104, 200, 200, 200, 200, 200], np.uint8)
    rim = mask & ~np.pad(np.ones((2, 2), bool), 2)
    image[rim] = rim_values
    out = apply_mask(image, mask, outside="edge")
    assert np.all(out[~mask] == (101 + 104) // 2)  # np.median gives 102.5, rounded down
    assert np.all(apply_mask(image, np.zeros((6, 6), bool), outside="edge") == 0)


def test_grow_into_bright_takes_the_rim_not_the_wall():
    from utmr.pipeline.vessel_mask import grow_into_bright

    image = np.full((20, 30), 20, np.uint8)
    image[:, 5:20] = 200  # the lumen, x 5..19
    image[:, 20] = 120  # its partial-volume rim
    image[:, 21] = 40  # the dark wall
    mask = np.zeros(image.shape, bool)
    mask[:, 8:19] = True  # a fill stopped short of the rim on both sides
    grown = grow_into_bright(mask, image, steps=3, level=0.5)
    assert np.array_equal(grown.any(axis=0).nonzero()[0], np.arange(5, 21))
    assert grown[:, 5:21].all()
    one = grow_into_bright(mask, image, steps=1, level=0.5)
    assert np.array_equal(one.any(axis=0).nonzero()[0], np.arange(7, 20))
    strict = grow_into_bright(mask, image, steps=3, level=0.7)  # the rim (120 < 140) stays out
    assert np.array_equal(strict.any(axis=0).nonzero()[0], np.arange(5, 20))
    assert np.array_equal(grow_into_bright(mask, image, steps=0, level=0.5), mask)
    with pytest.raises(ValueError, match="level"):
        grow_into_bright(mask, image, steps=1, level=1.5)
    with pytest.raises(ValueError, match="shape"):
        grow_into_bright(mask[:5], image, steps=0, level=0.5)


def test_closing_keeps_small_notches_not_a_wide_concavity():
    # two legs joined at the top (an inverted V, like the bifurcation) with a 2 x 3 px notch,
    # far enough from the frame's border for the closing not to reach it
    shape = np.zeros((120, 120), np.uint8)
    cv2.rectangle(shape, (30, 30), (78, 44), 1, -1)
    cv2.rectangle(shape, (30, 30), (44, 84), 1, -1)
    cv2.rectangle(shape, (64, 30), (78, 84), 1, -1)
    shape[36:39, 30:32] = 0
    contour = cv2.dilate(shape, np.ones((3, 3), np.uint8)) - shape  # the outline just outside
    seed = (37.0, 60.0)
    plain = flood_fill_mask(contour, seed, close_px=21)
    assert plain[70, 54]  # the closing fills the gap between the legs
    assert plain[37, 30]  # and the notch
    limited = flood_fill_mask(contour, seed, close_px=21, close_max_area_px=30)
    assert not limited[70, 54] and limited[37, 30]
    assert not (limited & ~plain).any()
    assert np.array_equal(flood_fill_mask(contour, seed, close_px=21, close_max_area_px=0), plain)
