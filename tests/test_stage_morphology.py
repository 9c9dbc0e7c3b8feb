"""Stage 4, morphology: each operation on a single pixel and on known shapes."""

import numpy as np
import pytest

from utmr.pipeline.morphology import apply_morphology, structuring_element
from utmr.pipeline.schema import MorphOp


def _pixel(size=15):
    image = np.zeros((size, size), np.uint8)
    image[size // 2, size // 2] = 255
    return image


@pytest.mark.parametrize("shape, expected", [
    ("rect", np.ones((5, 5), np.uint8)),
    ("cross", np.array([[0, 0, 1, 0, 0]] * 2 + [[1] * 5] + [[0, 0, 1, 0, 0]] * 2, np.uint8)),
    ("ellipse", np.array([[0, 0, 1, 0, 0], [1] * 5, [1] * 5, [1] * 5, [0, 0, 1, 0, 0]], np.uint8)),
])
def test_dilating_a_single_pixel_gives_the_kernel(shape, expected):
    out = apply_morphology(_pixel(), [MorphOp("dilate", 5, shape)])
    assert np.array_equal(out[5:10, 5:10] // 255, expected)
    assert np.count_nonzero(out) == expected.sum()
    assert np.array_equal(structuring_element(shape, 5), expected)


def test_erode_and_open_remove_a_single_pixel_close_keeps_it():
    assert not apply_morphology(_pixel(), [MorphOp("erode", 3, "rect")]).any()
    assert not apply_morphology(_pixel(), [MorphOp("open", 3, "rect")]).any()
    assert np.array_equal(apply_morphology(_pixel(), [MorphOp("close", 3, "rect")]), _pixel())


def test_close_fills_a_gap_in_a_line_and_open_removes_a_spur():
    line = np.zeros((11, 21), np.uint8)
    line[5, 2:19] = 255
    line[5, 10] = 0
    closed = apply_morphology(line, [MorphOp("close", 3, "rect")])
    assert closed[5, 10] == 255 and np.count_nonzero(closed) == 17
    block = np.zeros((20, 20), np.uint8)
    block[5:15, 5:15] = 255
    block[2:5, 9] = 255
    opened = apply_morphology(block, [MorphOp("open", 3, "rect")])
    assert not opened[2:5].any() and opened[5:15, 5:15].all()


def test_gradient_tophat_blackhat():
    block = np.zeros((20, 20), np.uint8)
    block[5:15, 5:15] = 255
    grad = apply_morphology(block, [MorphOp("gradient", 3, "rect")])
    assert grad[4, 10] == 255 and grad[5, 10] == 255 and grad[10, 10] == 0 and grad[3, 10] == 0
    spot = block.copy()
    spot[10, 10] = 0
    assert np.array_equal(np.nonzero(apply_morphology(spot, [MorphOp("blackhat", 3, "rect")])), ([10], [10]))
    bump = np.zeros((20, 20), np.uint8)
    bump[10, 10] = 255
    assert np.array_equal(apply_morphology(bump, [MorphOp("tophat", 3, "rect")]), bump)


def test_operations_run_in_order():
    a = apply_morphology(_pixel(), [MorphOp("dilate", 3, "rect"), MorphOp("erode", 3, "rect")])
    b = apply_morphology(_pixel(), [MorphOp("erode", 3, "rect"), MorphOp("dilate", 3, "rect")])
    assert np.array_equal(a, _pixel()) and not b.any()


def test_no_operations_return_the_input():
    image = _pixel()
    assert apply_morphology(image, []) is image
