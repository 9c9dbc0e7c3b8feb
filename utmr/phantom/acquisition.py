"""Simulated acquisition: k-space truncation, segmented phase encoding, Rician noise, storage.

The scene is built on a grid ``f`` times finer than the native matrix. Its 2-D FFT is cropped
to the native matrix (k-space truncation, hence the limited resolution and Gibbs ringing), with
a linear phase so that native pixel ``j`` samples the scene at high-resolution coordinate
``(j + 0.5) f - 0.5`` (the centre of the native pixel, OpenCV convention). Phase encoding runs
along the columns (horizontal); with ``n`` interleaved segments, line ``m`` is acquired in
segment ``m mod n``, so anything that moves between segments ghosts sideways at multiples of
``cols / n`` pixels. Complex Gaussian noise is added before the magnitude (Rician statistics).
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from utmr.phantom.config import PhantomConfig


class KSpaceSampler:
    """Crops high-resolution images to native k-space and reconstructs native magnitude frames."""

    def __init__(self, config: PhantomConfig):
        f = config.oversampling
        self.config = config
        self.shape = (config.rows, config.cols)
        self.hr_shape = (config.rows * f, config.cols * f)
        shift = (f - 1) / 2.0
        self._index = []
        self._k = []  # signed native frequencies per axis
        ramps = []
        for n, big in zip(self.shape, self.hr_shape):
            k = np.round(np.fft.fftfreq(n) * n).astype(int)
            self._index.append(np.mod(k, big))
            self._k.append(k)
            ramps.append(np.exp(2j * np.pi * k * shift / big))
        scale = (self.shape[0] * self.shape[1]) / (self.hr_shape[0] * self.hr_shape[1])
        taper = [self._tukey(n, config.kspace_filter) for n in self.shape]
        self._weight = (np.outer(ramps[0] * taper[0], ramps[1] * taper[1]) * scale).astype(np.complex64)
        segments = config.ghost_segments if config.ghosting else 1
        k_pe = np.round(np.fft.fftfreq(config.cols) * config.cols).astype(int)
        self.segment_of_column = np.mod(k_pe + config.cols // 2, segments)
        self.n_segments = segments

    @staticmethod
    def _tukey(n: int, fraction: float) -> np.ndarray:
        """Tukey taper over signed frequencies: 1 in the centre, cosine to 0.5 at the k-space edge."""
        if fraction <= 0:
            return np.ones(n)
        k = np.abs(np.fft.fftfreq(n)) * 2.0  # 0 at the centre, 1 at the edge
        start = 1.0 - fraction
        x = np.clip((k - start) / fraction, 0.0, 1.0)
        return 1.0 - 0.25 * (1.0 - np.cos(np.pi * x))

    def kspace(self, image_hr: np.ndarray) -> np.ndarray:
        """Native-size k-space (complex64, FFT order) of a high-resolution image."""
        full = sfft.fft2(image_hr.astype(np.complex64, copy=False), workers=1)
        return full[np.ix_(self._index[0], self._index[1])] * self._weight

    def kspace_window(self, patch_hr: np.ndarray, row0: int, col0: int) -> np.ndarray:
        """Native k-space of an image that is zero except ``patch_hr`` placed at ``(row0, col0)``.

        Same result as :meth:`kspace` of the full image, computed from the patch alone: a
        column FFT of the patch's columns, cropped, then a row FFT of the kept rows.
        """
        big_r, big_c = self.hr_shape
        along_rows = sfft.fft(patch_hr, n=big_r, axis=0, workers=1)[self._index[0]]
        along_rows *= np.exp(-2j * np.pi * self._k[0] * row0 / big_r).astype(np.complex64)[:, None]
        spectrum = sfft.fft(along_rows, n=big_c, axis=1, workers=1)[:, self._index[1]]
        spectrum *= np.exp(-2j * np.pi * self._k[1] * col0 / big_c).astype(np.complex64)[None, :]
        return spectrum * self._weight

    def combine_segments(self, kspaces: list[np.ndarray]) -> np.ndarray:
        """One frame's k-space from the k-space of the scene during each segment (in time order)."""
        if len(kspaces) == 1:
            return kspaces[0]
        out = np.empty_like(kspaces[0])
        for s, k in enumerate(kspaces):
            columns = self.segment_of_column == s
            out[:, columns] = k[:, columns]
        return out

    @staticmethod
    def image(kspace: np.ndarray) -> np.ndarray:
        """Complex native image from native k-space."""
        return sfft.ifft2(kspace, workers=1)


def rician_magnitude(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """``|image + n|`` with complex Gaussian noise ``n`` of ``sigma`` per channel (float32)."""
    if sigma <= 0:
        return np.abs(image).astype(np.float32)
    noise = rng.standard_normal((2, *image.shape), dtype=np.float32) * np.float32(sigma)
    return np.hypot(image.real + noise[0], image.imag + noise[1]).astype(np.float32)


def to_stored(magnitude: np.ndarray, config: PhantomConfig) -> np.ndarray:
    """Stored integers (uint16, ``bits_stored`` bits) such that ``stored * slope`` ~ ``magnitude``."""
    top = 2**config.bits_stored - 1
    return np.clip(np.rint(magnitude / config.rescale_slope), 0, top).astype(np.uint16)
