"""Known-answer tests for the markers' sub-pixel placement (utmr.pipeline.subpixel)."""

import numpy as np
import pytest

from utmr.pipeline.subpixel import MAX_DRIFT_PX, MIN_RING_PX, detrended_centroid

SHAPE = (48, 64)
YY, XX = np.mgrid[: SHAPE[0], : SHAPE[1]].astype(float)


def void_frame(x, y, *, level=200.0, slope_x=0.0, slope_y=0.0, depth=80.0, sigma=0.8):
    """A plane ``level + slope_x (x - 32) + slope_y (y - 24)`` (gray per px) with a dark Gaussian
    void (``depth`` gray, ``sigma`` px) centred on (x, y)."""
    plane = level + slope_x * (XX - 32) + slope_y * (YY - 24)
    return plane - depth * np.exp(-((XX - x) ** 2 + (YY - y) ** 2) / (2 * sigma**2))


def darkest_pixel(image, x, y, reach=3):
    """The darkest pixel within ``reach`` px of (x, y), as [x, y]."""
    near = np.hypot(XX - x, YY - y) <= reach
    index = np.argmin(np.where(near, image, np.inf))
    return np.array([XX.flat[index], YY.flat[index]])


def place(image, start, lumen=None, **kwargs):
    """The positions :func:`detrended_centroid` gives (a lumen of the whole frame by default)."""
    lumen = np.ones(SHAPE, bool) if lumen is None else lumen
    return detrended_centroid(image, np.asarray(start, float), lumen=lumen, **kwargs).xy


@pytest.mark.parametrize("x, y", [(30.0, 20.0), (30.3, 20.6), (31.7, 23.2)])
def test_finds_a_void_on_a_flat_lumen(x, y):
    found = place(void_frame(x, y), [[round(x) + 0.4, round(y) - 0.4]])
    assert np.hypot(*(found[0] - (x, y))) < 0.08


def test_a_sloping_lumen_does_not_pull_the_void_downhill():
    # 40 gray per px down towards the left: the darkest pixel near a void of depth 80 lies 2 px left
    x, y = 30.3, 20.6
    image = void_frame(x, y, slope_x=40.0)
    assert darkest_pixel(image, x, y)[0] <= 28
    found = place(image, [[29.0, 21.0]])
    assert np.hypot(*(found[0] - (x, y))) < 0.1
    flat = place(void_frame(x, y), [[29.0, 21.0]])
    assert np.allclose(found, flat, atol=0.02), "a plane under the void changes nothing"


def test_dark_pixels_outside_the_lumen_do_not_count():
    x, y = 30.0, 20.0
    image = void_frame(x, y)
    image[:, 33:] = 0.0  # dark wall and background from 3 px right of the void
    lumen = np.ones(SHAPE, bool)
    lumen[:, 33:] = False
    found = place(image, [[30.4, 20.3]], lumen)
    assert np.hypot(*(found[0] - (x, y))) < 0.1
    spoiled = place(image, [[30.4, 20.3]])
    assert np.hypot(*(spoiled[0] - (x, y))) > 0.3, "counted as lumen, the dark beyond tilts the plane"


def test_markers_without_enough_lumen_around_them_stay():
    image = void_frame(30.0, 20.0)
    lumen = np.zeros(SHAPE, bool)
    lumen[19:22, 29:32] = True  # the void's own pixels only: no ring to fit a plane to
    assert (lumen & (np.hypot(XX - 30, YY - 20) > 2.0)).sum() < MIN_RING_PX
    start = np.array([[30.4, 20.3], [5.0, 5.0]])
    placed = detrended_centroid(image, start, lumen=lumen)
    assert np.array_equal(placed.xy, start) and np.isnan(placed.roundness).all()


@pytest.mark.parametrize("level", [120.0, -500.0, 60000.0])
def test_flat_patches_leave_markers_in_place(level):
    start = np.array([[10.2, 10.7], [40.0, 30.0]])
    placed = detrended_centroid(np.full(SHAPE, level), start, lumen=np.ones(SHAPE, bool))
    assert np.allclose(placed.xy, start, atol=1e-9, rtol=0) and np.isnan(placed.roundness).all()


def test_negative_and_large_gray_levels_give_the_same_place():
    image = void_frame(30.3, 20.6)
    lumen = np.ones(SHAPE, bool)
    start = [[30.0, 21.0]]
    expected = place(image, start, lumen)
    assert np.allclose(place(image - 700.0, start, lumen), expected, atol=1e-6)
    assert np.allclose(place(image * 250.0, start, lumen), expected, atol=1e-6)


@pytest.mark.parametrize("x, y", [(1.3, 20.4), (62.2, 46.1)])
def test_voids_at_the_frame_border_are_found(x, y):
    found = place(void_frame(x, y), [[x + 0.4, y - 0.3]])
    assert np.hypot(*(found[0] - (x, y))) < 0.25


def test_a_marker_beyond_the_frame_stays_finite_and_within_the_drift_limit():
    found = place(void_frame(1.0, 20.0), [[-3.0, 20.0]])
    assert np.isfinite(found).all() and np.all(np.abs(found - (-3.0, 20.0)) <= MAX_DRIFT_PX + 1e-9)


def test_each_marker_moves_to_its_own_void_and_input_is_not_changed():
    voids = [(12.3, 10.8), (40.6, 30.2), (52.1, 12.4)]
    image = sum(void_frame(x, y, level=0.0) for x, y in voids) + 200.0
    start = np.array([[12.8, 10.2], [40.0, 30.5], [52.5, 12.0]])
    before = start.copy()
    found = place(image, start)
    assert np.array_equal(start, before)
    assert np.all(np.hypot(*(found - np.array(voids)).T) < 0.08)


def test_a_marker_moves_at_most_the_drift_limit():
    # a marker 3 px from the only void in reach: it heads for it but stops MAX_DRIFT_PX away
    found = place(void_frame(33.0, 20.0, depth=120.0, sigma=1.2), [[30.0, 20.0]])
    assert found[0, 0] > 30.5 and found[0, 0] <= 30.0 + MAX_DRIFT_PX + 1e-9
    assert abs(found[0, 1] - 20.0) < 0.05


def test_roundness_tells_a_void_from_a_dark_line():
    void = detrended_centroid(void_frame(30.3, 20.6), np.array([[30.0, 21.0]]), lumen=np.ones(SHAPE, bool))
    assert void.roundness[0] > 0.8
    # the lumen from x = 29.5 px on, its first column darkened along the wall (a dark wall line)
    lumen = XX >= 29.5
    wall = np.where(lumen, 200.0, 30.0) - 80.0 * np.exp(-((XX - 29.5) ** 2) / (2 * 0.8**2))
    streak = detrended_centroid(wall, np.array([[30.6, 21.0]]), lumen=lumen)
    assert streak.roundness[0] < 0.1
    assert abs(streak.xy[0, 0] - 30.0) < 0.05, "the weights lie in the lumen's first column"


def test_empty_input_and_bad_arguments():
    lumen = np.ones(SHAPE, bool)
    empty = detrended_centroid(np.zeros(SHAPE), np.zeros((0, 2)), lumen=lumen)
    assert empty.xy.shape == (0, 2) and empty.roundness.shape == (0,)
    with pytest.raises(ValueError, match="ring_width_px >= 1"):
        detrended_centroid(np.zeros(SHAPE), np.zeros((1, 2)), lumen=lumen, ring_width_px=0.5)
    with pytest.raises(ValueError, match="radius_px > 0"):
        detrended_centroid(np.zeros(SHAPE), np.zeros((1, 2)), lumen=lumen, radius_px=0.0)
    with pytest.raises(ValueError, match="one shape"):
        detrended_centroid(np.zeros(SHAPE), np.zeros((1, 2)), lumen=lumen[:10])
