"""Stage 2: Gaussian low-pass filtering in the frequency domain.

The filter's frequency response is ``gain * exp(-2 pi^2 (sigma_x^2 fx^2 + sigma_y^2 fy^2))``
with ``fx``, ``fy`` in cycles per pixel and the sigmas in pixels, i.e. the response of a spatial
Gaussian of those standard deviations. It is built once per (shape, sigma_x, sigma_y, gain) and
cached, already laid out as OpenCV's packed real spectrum (CCS) with the inverse transform's
``1 / (rows * cols)`` folded in, so filtering a frame is one ``cv2.dft``, one multiplication
and one ``cv2.idft``.

The transform is periodic: within about ``4 * sigma`` px of a border the output mixes in the
opposite border (it differs there from ``cv2.GaussianBlur``, which reflects the border).
Further in, the output agrees with ``cv2.GaussianBlur`` (same sigmas, kernel of +-4 sigma) to
within one gray level after rounding for sigmas of 0.8 px and more; below that the sampled
kernel of ``cv2.GaussianBlur`` departs from a true Gaussian and the two differ by up to two
gray levels.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np


def _check(shape: tuple[int, int], sigma_x: float, sigma_y: float, gain: float) -> None:
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"shape {shape!r} is not (rows, cols)")
    if not (sigma_x > 0 and sigma_y > 0):
        raise ValueError(f"sigmas must be positive, got sigma_x={sigma_x}, sigma_y={sigma_y}")
    if not gain > 0:
        raise ValueError(f"gain must be positive, got {gain}")


@functools.lru_cache(maxsize=16)
def _response(shape: tuple[int, int], sigma_x: float, sigma_y: float, gain: float) -> np.ndarray:
    rows, cols = shape
    fy = np.fft.fftfreq(rows)[:, None]
    fx = np.fft.fftfreq(cols)[None, :]
    response = gain * np.exp(-2.0 * np.pi**2 * ((sigma_x * fx) ** 2 + (sigma_y * fy) ** 2))
    response.setflags(write=False)
    return response


@functools.lru_cache(maxsize=16)
def _packed_multiplier(shape: tuple[int, int], sigma_x: float, sigma_y: float, gain: float) -> np.ndarray:
    response = _response(shape, sigma_x, sigma_y, gain) / (shape[0] * shape[1])
    kernel = np.real(np.fft.ifft2(response)).astype(np.float32)
    packed_response = cv2.dft(kernel)
    # Multiplying a packed spectrum by a real, even response scales each Re and Im slot by the
    # response at that slot's frequency; applying the response to an all-ones packed spectrum
    # gives exactly that per-slot factor.
    multiplier = cv2.mulSpectrums(np.ones_like(packed_response), packed_response, 0)
    multiplier = np.ascontiguousarray(multiplier, dtype=np.float32)
    multiplier.setflags(write=False)
    return multiplier


def filter_spectrum(shape: tuple[int, int], *, sigma_x: float, sigma_y: float, gain: float = 1.0) -> np.ndarray:
    """The filter's frequency response for an image of ``shape`` (rows, cols), zero frequency
    at the centre (``np.fft.fftshift`` order), values in ``0 .. gain``. Cached; read-only."""
    _check(shape, sigma_x, sigma_y, gain)
    return _shifted_response(tuple(shape), float(sigma_x), float(sigma_y), float(gain))


@functools.lru_cache(maxsize=16)
def _shifted_response(shape: tuple[int, int], sigma_x: float, sigma_y: float, gain: float) -> np.ndarray:
    shifted = np.fft.fftshift(_response(shape, sigma_x, sigma_y, gain))
    shifted.setflags(write=False)
    return shifted


def log_magnitude_spectrum(image: np.ndarray) -> np.ndarray:
    """``log(1 + |FFT(image)|)`` of a 2-D image, zero frequency at the centre (float64)."""
    return np.fft.fftshift(np.log1p(np.abs(np.fft.fft2(np.asarray(image, dtype=np.float64)))))


def fft_gaussian_lowpass(image: np.ndarray, *, sigma_x: float, sigma_y: float, gain: float = 1.0) -> np.ndarray:
    """Low-pass a 2-D image with a Gaussian of ``sigma_x``, ``sigma_y`` px (x = columns,
    y = rows) and DC ``gain``, in the frequency domain. Returns uint8, rounded and saturated
    to 0..255 (periodic boundary, see the module docstring)."""
    if image.ndim != 2:
        raise ValueError(f"fft_gaussian_lowpass needs a 2-D image, got shape {image.shape}")
    shape = (int(image.shape[0]), int(image.shape[1]))
    _check(shape, sigma_x, sigma_y, gain)
    multiplier = _packed_multiplier(shape, float(sigma_x), float(sigma_y), float(gain))
    spectrum = cv2.dft(np.asarray(image, dtype=np.float32))
    np.multiply(spectrum, multiplier, out=spectrum)
    filtered = cv2.idft(spectrum, flags=cv2.DFT_REAL_OUTPUT)
    return cv2.add(filtered, np.zeros_like(filtered), dtype=cv2.CV_8U)
