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


@functools.lru_cache(maxsize=32)
def _packed_multiplier(shape: tuple[int, int], sigma_x: float, sigma_y: float, gain: float) -> np.ndarray:
    """The response laid out like OpenCV's packed real spectrum (CCS) of a ``shape`` image, with
    ``1 / (rows * cols)`` folded in. In CCS, column 0 (and column ``cols - 1`` for even
    ``cols``) holds the packed 1-D spectrum of a column: row 0 is frequency 0, rows ``2j - 1``
    and ``2j`` are the real and imaginary parts at row frequency ``j``. The other columns hold
    (real, imaginary) pairs, columns ``2k - 1`` and ``2k`` at column frequency ``k``, for every
    row frequency. The Gaussian is real and even, so both parts get the same factor."""
    rows, cols = shape
    hy = np.exp(-2.0 * np.pi**2 * (sigma_y * np.fft.fftfreq(rows)) ** 2)
    hx = np.exp(-2.0 * np.pi**2 * (sigma_x * np.fft.fftfreq(cols)) ** 2)
    packed_rows = hy[(np.arange(rows) + 1) // 2]
    pairs = (cols - 1) // 2
    multiplier = np.empty(shape, dtype=np.float64)
    multiplier[:, 0] = packed_rows * hx[0]
    multiplier[:, 1:1 + 2 * pairs] = hy[:, None] * hx[(np.arange(1, 1 + 2 * pairs) + 1) // 2][None, :]
    if cols % 2 == 0 and cols > 1:
        multiplier[:, cols - 1] = packed_rows * hx[cols // 2]
    multiplier = (multiplier * (gain / (rows * cols))).astype(np.float32)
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


def efficient_span(lo: int, hi: int, size: int) -> tuple[int, int]:
    """``lo .. hi`` (px, end excluded) grown to an efficient DFT length
    (``cv2.getOptimalDFTSize``: few distinct lengths, so the cached responses are reused from
    frame to frame), or the whole ``0 .. size`` if it reaches a border (so the wrap-around is
    the whole frame's)."""
    if lo <= 0 or hi >= size:
        return 0, size
    length = cv2.getOptimalDFTSize(hi - lo)
    if length >= size:
        return 0, size
    hi = min(size, lo + length)
    return hi - length, hi


def lowpass_in_box(image: np.ndarray, box: tuple[int, int, int, int], *, sigma_x: float, sigma_y: float,
                   gain: float = 1.0) -> np.ndarray:
    """:func:`fft_gaussian_lowpass` of a uint8 ``image`` that is constant outside ``box``
    ``(x0, y0, x1, y1)`` (ends excluded; e.g. a masked image): only the box grown by
    ``4 * sigma + 1`` px is transformed, and outside that the result is the constant times
    ``gain``. Along an axis where the grown box reaches the frame's border the whole axis is
    transformed. Equal to filtering the whole frame to within one gray level."""
    rows, cols = image.shape
    mx, my = int(np.ceil(4.0 * sigma_x)) + 1, int(np.ceil(4.0 * sigma_y)) + 1
    x0, x1 = efficient_span(box[0] - mx, box[2] + mx, cols)
    y0, y1 = efficient_span(box[1] - my, box[3] + my, rows)
    if x0 == 0 and y0 == 0 and x1 == cols and y1 == rows:
        return fft_gaussian_lowpass(image, sigma_x=sigma_x, sigma_y=sigma_y, gain=gain)
    constant = image[0, 0] if y0 > 0 or x0 > 0 else image[-1, -1]
    out = np.full(image.shape, np.uint8(min(255, int(np.floor(float(constant) * gain + 0.5)))), np.uint8)
    if x1 > x0 and y1 > y0:
        out[y0:y1, x0:x1] = fft_gaussian_lowpass(image[y0:y1, x0:x1], sigma_x=sigma_x, sigma_y=sigma_y, gain=gain)
    return out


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
    filtered = cv2.idft(spectrum, spectrum, flags=cv2.DFT_REAL_OUTPUT)  # in place
    cv2.max(filtered, 0.0, dst=filtered)
    return cv2.convertScaleAbs(filtered)  # non-negative now, so it only rounds and saturates
