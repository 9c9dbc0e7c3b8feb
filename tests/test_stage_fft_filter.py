"""Stage 2, Gaussian low-pass in the frequency domain: agreement with a spatial blur, cache."""

import cv2
import numpy as np
import pytest

from utmr.pipeline import fft_filter
from utmr.pipeline.fft_filter import filter_spectrum, fft_gaussian_lowpass, log_magnitude_spectrum, lowpass_in_box


def _image(shape, seed=0):
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur((rng.random(shape) * 255).astype(np.uint8), (0, 0), 1.0)
    cv2.circle(image, (shape[1] // 2, shape[0] // 2), min(shape) // 5, 230, -1)
    return image


@pytest.mark.parametrize("shape", [(320, 320), (131, 97)])
@pytest.mark.parametrize("sx, sy", [(1.0, 1.0), (2.5, 1.3), (0.8, 3.0)])
def test_agrees_with_a_spatial_gaussian_away_from_the_borders(shape, sx, sy):
    image = _image(shape)
    out = fft_gaussian_lowpass(image, sigma_x=sx, sigma_y=sy)
    kx, ky = 2 * int(np.ceil(4 * sx)) + 1, 2 * int(np.ceil(4 * sy)) + 1
    ref = cv2.GaussianBlur(image.astype(np.float32), (kx, ky), sx, sigmaY=sy)
    mx, my = int(np.ceil(4 * sx)) + 1, int(np.ceil(4 * sy)) + 1
    diff = np.abs(out.astype(np.float64) - ref)[my:-my, mx:-mx]
    assert out.dtype == np.uint8 and out.shape == shape
    assert diff.max() <= 1.0


def test_sigma_x_blurs_columns_only():
    image = np.zeros((64, 64), np.uint8)
    image[:, 32] = 200
    out = fft_gaussian_lowpass(image, sigma_x=2.0, sigma_y=0.1).astype(int)
    assert np.all(out == out[0])
    assert out[0, 32] < 200 and out[0, 34] > 0
    vertical = fft_gaussian_lowpass(image.T.copy(), sigma_x=0.1, sigma_y=2.0)
    assert np.array_equal(vertical, out.T.astype(np.uint8))


def test_gain_scales_and_saturates():
    flat = np.full((32, 48), 100, np.uint8)
    assert np.all(fft_gaussian_lowpass(flat, sigma_x=1, sigma_y=1, gain=1.5) == 150)
    assert np.all(fft_gaussian_lowpass(flat, sigma_x=1, sigma_y=1, gain=3.0) == 255)


def test_filter_spectrum_is_a_centred_gaussian_and_cached():
    fft_filter._packed_multiplier.cache_clear()
    h = filter_spectrum((64, 64), sigma_x=2.0, sigma_y=2.0, gain=2.0)
    assert h.shape == (64, 64) and h[32, 32] == pytest.approx(2.0)
    assert h[32, 40] == pytest.approx(2.0 * np.exp(-2 * np.pi**2 * 4 * (8 / 64) ** 2))
    assert not h.flags.writeable
    image = _image((64, 64))
    fft_gaussian_lowpass(image, sigma_x=2.0, sigma_y=2.0)
    fft_gaussian_lowpass(image, sigma_x=2.0, sigma_y=2.0)
    info = fft_filter._packed_multiplier.cache_info()
    assert (info.misses, info.hits) == (1, 1)
    fft_gaussian_lowpass(image, sigma_x=2.5, sigma_y=2.0)
    assert fft_filter._packed_multiplier.cache_info().misses == 2


def test_log_magnitude_spectrum_peaks_at_the_centre_for_a_flat_image():
    s = log_magnitude_spectrum(np.full((16, 20), 3, np.uint8))
    assert s.shape == (16, 20) and np.unravel_index(np.argmax(s), s.shape) == (8, 10)
    assert s[8, 10] == pytest.approx(np.log1p(3 * 16 * 20))


def test_refuses_bad_sigmas():
    with pytest.raises(ValueError, match="sigmas must be positive"):
        fft_gaussian_lowpass(np.zeros((8, 8), np.uint8), sigma_x=0, sigma_y=1)


@pytest.mark.parametrize("box", [(40, 30, 90, 200), (0, 0, 30, 30), (100, 150, 160, 240), (0, 0, 160, 240)])
@pytest.mark.parametrize("fill", [0, 120])
def test_lowpass_in_a_box_equals_the_whole_frame_within_one_level(box, fill):
    image = np.full((240, 160), fill, np.uint8)
    x0, y0, x1, y1 = box
    image[y0:y1, x0:x1] = _image((y1 - y0, x1 - x0), seed=3)
    full = fft_gaussian_lowpass(image, sigma_x=1.5, sigma_y=2.0, gain=1.2).astype(int)
    part = lowpass_in_box(image, box, sigma_x=1.5, sigma_y=2.0, gain=1.2).astype(int)
    assert np.abs(full - part).max() <= 1


def test_packed_multiplier_matches_the_spectrum_of_the_periodic_kernel():
    for shape in [(64, 64), (31, 47), (1, 10), (9, 1), (5, 4)]:
        response = fft_filter._response(shape, 1.3, 2.1, 1.0) / (shape[0] * shape[1])
        kernel = np.real(np.fft.ifft2(response)).astype(np.float32)
        ccs = cv2.dft(kernel)
        expected = cv2.mulSpectrums(np.ones_like(ccs), ccs, 0)
        got = fft_filter._packed_multiplier(shape, 1.3, 2.1, 1.0)
        assert np.allclose(got, expected, rtol=1e-4, atol=1e-5 * float(got.max())), shape
