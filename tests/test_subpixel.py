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


@pytest.mark.parametrize("x, y", [(30.0, 20.0), (30.3, 20.6), (31.7, 23.2)])
def test_finds_a_void_on_a_flat_lumen(x, y):
    start = np.array([[round(x) + 0.4, round(y) - 0.4]])
    found = detrended_centroid(void_frame(x, y), start, lumen=np.ones(SHAPE, bool))
    assert np.hypot(*(found[0] - (x, y))) < 0.08


def test_a_sloping_lumen_does_not_pull_the_void_downhill():
    # 40 gray per px down towards the left: the darkest pixel near a void of depth 80 lies 2 px left
    x, y = 30.3, 20.6
    image = void_frame(x, y, slope_x=40.0)
    assert darkest_pixel(image, x, y)[0] <= 28
    found = detrended_centroid(image, np.array([[29.0, 21.0]]), lumen=np.ones(SHAPE, bool))
    assert np.hypot(*(found[0] - (x, y))) < 0.1
    flat = detrended_centroid(void_frame(x, y), np.array([[29.0, 21.0]]), lumen=np.ones(SHAPE, bool))
    assert np.allclose(found, flat, atol=0.02), "a plane under the void changes nothing"


def test_dark_pixels_outside_the_lumen_do_not_count():
    x, y = 30.0, 20.0
    image = void_frame(x, y)
    image[:, 33:] = 0.0  # dark wall and background from 3 px right of the void
    lumen = np.ones(SHAPE, bool)
    lumen[:, 33:] = False
    found = detrended_centroid(image, np.array([[30.4, 20.3]]), lumen=lumen)
    assert np.hypot(*(found[0] - (x, y))) < 0.1
    spoiled = detrended_centroid(image, np.array([[30.4, 20.3]]), lumen=np.ones(SHAPE, bool))
    assert np.hypot(*(spoiled[0] - (x, y))) > 0.3, "counted as lumen, the dark beyond tilts the plane"


def test_markers_without_enough_lumen_around_them_stay():
    image = void_frame(30.0, 20.0)
    lumen = np.zeros(SHAPE, bool)
    lumen[19:22, 29:32] = True  # the void's own pixels only: no ring to fit a plane to
    assert (lumen & (np.hypot(XX - 30, YY - 20) > 2.0)).sum() < MIN_RING_PX
    start = np.array([[30.4, 20.3], [5.0, 5.0]])
    assert np.array_equal(detrended_centroid(image, start, lumen=lumen), start)


def test_flat_patches_and_frame_corners_leave_markers_in_place():
    flat = np.full(SHAPE, 120.0)
    start = np.array([[10.2, 10.7], [0.0, 0.0], [63.0, 47.0]])
    assert np.array_equal(detrended_centroid(flat, start, lumen=np.ones(SHAPE, bool)), start)


def test_each_marker_moves_to_its_own_void_and_input_is_not_changed():
    voids = [(12.3, 10.8), (40.6, 30.2), (52.1, 12.4)]
    image = sum(void_frame(x, y, level=0.0) for x, y in voids) + 200.0
    start = np.array([[12.8, 10.2], [40.0, 30.5], [52.5, 12.0]])
    before = start.copy()
    found = detrended_centroid(image, start, lumen=np.ones(SHAPE, bool))
    assert np.array_equal(start, before)
    assert np.all(np.hypot(*(found - np.array(voids)).T) < 0.08)


def test_empty_input_and_bad_arguments():
    lumen = np.ones(SHAPE, bool)
    assert detrended_centroid(np.zeros(SHAPE), np.zeros((0, 2)), lumen=lumen).shape == (0, 2)
    with pytest.raises(ValueError, match="radius_px < ring_px"):
        detrended_centroid(np.zeros(SHAPE), np.zeros((1, 2)), lumen=lumen, radius_px=4.0, ring_px=4.0)
    with pytest.raises(ValueError, match="one shape"):
        detrended_centroid(np.zeros(SHAPE), np.zeros((1, 2)), lumen=lumen[:10])


def test_a_marker_moves_at_most_the_drift_limit():
    # a marker 3 px from the only void in reach: it heads for it but stops MAX_DRIFT_PX away
    image = void_frame(33.0, 20.0, depth=120.0, sigma=1.2)
    found = detrended_centroid(image, np.array([[30.0, 20.0]]), lumen=np.ones(SHAPE, bool), radius_px=1.5,
                               ring_px=4.0)
    assert found[0, 0] > 30.5 and found[0, 0] <= 30.0 + MAX_DRIFT_PX + 1e-9
    assert abs(found[0, 1] - 20.0) < 0.05
