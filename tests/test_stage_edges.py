"""Stage 3, Canny edges: a bright square gives its outline."""

import numpy as np
import pytest

from utmr.pipeline.edges import canny_edges


def _square():
    image = np.full((60, 60), 20, np.uint8)
    image[20:40, 20:40] = 200
    return image


@pytest.mark.parametrize("aperture", [3, 5, 7])
@pytest.mark.parametrize("l2", [False, True])
def test_square_outline(aperture, l2):
    edges = canny_edges(_square(), low_threshold=100, high_threshold=300, aperture=aperture, l2_gradient=l2)
    assert edges.dtype == np.uint8 and set(np.unique(edges)) == {0, 255}
    rows, cols = np.nonzero(edges)
    assert 18 <= rows.min() <= 20 and 39 <= rows.max() <= 41
    assert 18 <= cols.min() <= 20 and 39 <= cols.max() <= 41
    assert not edges[25:35, 25:35].any()
    assert not edges[:15].any() and not edges[45:].any()
    for r in range(22, 38):
        assert edges[r, 17:23].any() and edges[r, 37:43].any()


def test_thresholds_above_the_step_find_nothing():
    assert not canny_edges(_square(), low_threshold=2000, high_threshold=2000).any()
    assert not canny_edges(np.full((30, 30), 90, np.uint8), low_threshold=1, high_threshold=2).any()


def test_thresholds_are_scaled_for_the_aperture():
    # A smooth edge (about 5 gray levels per px at its centre): 3 x 3 Sobel gradient 40.
    ramp = np.clip(np.arange(60) * 5.0 - 50.0, 0, 40) + 100
    image = np.tile(ramp, (40, 1)).astype(np.uint8)
    for aperture in (3, 5, 7):
        assert canny_edges(image, low_threshold=30, high_threshold=35, aperture=aperture).any(), aperture
        assert not canny_edges(image, low_threshold=45, high_threshold=45, aperture=aperture).any(), aperture


def test_refuses_bad_aperture():
    with pytest.raises(ValueError, match="aperture"):
        canny_edges(_square(), low_threshold=1, high_threshold=2, aperture=4)
