"""Stage 1, gray-level slicing: known answers on ramps, saturation, equalisation, histogram."""

import cv2
import numpy as np
import pytest

from utmr.pipeline.slicing import equalization_lut, gray_slice, histogram, log_histogram, slicing_lut

RAMP = np.arange(256, dtype=np.uint8).reshape(16, 16)


def test_identity_by_default():
    assert np.array_equal(gray_slice(RAMP), RAMP)


def test_offset_saturates_without_wrapping():
    up = gray_slice(RAMP, offset=100).ravel().astype(int)
    assert np.array_equal(up, np.minimum(np.arange(256) + 100, 255))
    down = gray_slice(RAMP, offset=-100).ravel().astype(int)
    assert np.array_equal(down, np.maximum(np.arange(256) - 100, 0))
    assert up[200] == 255 and down[50] == 0


def test_boost_acts_on_the_range_only_and_saturates():
    out = gray_slice(RAMP, boost_range=(100, 150), boost=120).ravel().astype(int)
    v = np.arange(256)
    expected = np.where((v >= 100) & (v <= 150), np.minimum(v + 120, 255), v)
    assert np.array_equal(out, expected)
    assert out[99] == 99 and out[100] == 220 and out[140] == 255 and out[151] == 151


def test_offset_and_boost_add_up_before_saturating():
    lut = slicing_lut(offset=-50, boost_range=(0, 255), boost=60).astype(int)
    assert np.array_equal(lut, np.clip(np.arange(256) + 10, 0, 255))
    lut = slicing_lut(offset=200, boost_range=(0, 10), boost=-255).astype(int)
    assert lut[5] == 0 and lut[11] == 211


def test_equalisation_matches_opencv():
    rng = np.random.default_rng(1)
    image = np.clip(rng.normal(90, 20, (64, 80)), 0, 255).astype(np.uint8)
    assert np.array_equal(gray_slice(image, equalize=True), cv2.equalizeHist(image))
    assert np.array_equal(equalization_lut(np.r_[np.zeros(10), 5, np.zeros(245)]), np.arange(256))


def test_equalisation_within_a_mask_uses_only_masked_pixels():
    image = np.zeros((10, 10), np.uint8)
    image[:, 5:] = np.array([100, 110, 120, 130, 140], np.uint8)
    mask = np.zeros((10, 10), np.uint8)
    mask[:, 5:] = 1
    out = gray_slice(image, equalize=True, mask=mask)
    assert list(out[0, 5:]) == [0, 64, 128, 191, 255]


def test_histogram_and_log_histogram():
    counts = histogram(RAMP)
    assert counts.shape == (256,) and np.all(counts == 1)
    image = np.full((4, 5), 7, np.uint8)
    assert histogram(image)[7] == 20 and histogram(image).sum() == 20
    assert log_histogram(image)[7] == pytest.approx(np.log(21))
    assert log_histogram(image)[8] == 0.0


def test_refuses_non_uint8():
    with pytest.raises(ValueError, match="2-D uint8"):
        gray_slice(RAMP.astype(np.float32))
