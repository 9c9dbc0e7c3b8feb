"""Susceptibility voids from a physical model: the dipole field of a magnetised sphere.

A paramagnetic marker (or an air bubble) of radius ``a`` and volume susceptibility difference
``dchi`` in a field ``B0`` shifts the local resonance frequency by

    df(x, y, z) = F * (3 cos^2(theta) - 1) / r^3,    F = dchi / 3 * gamma_bar * B0 * a^3  (Hz mm^3)

where ``theta`` is the angle to B0. B0 (head to feet) is the vertical image axis ``y``. Each
sub-voxel then contributes ``exp(-2 pi i df t)`` after a dephasing time ``t`` (the echo time
for gradient echo, a short residual for spin echo) and is displaced along the vertical
read-out direction by ``df / pixel bandwidth`` pixels (pile-up and gaps). The material itself
gives no signal. Summing those contributions through the slice thickness gives a complex
modulation of the image around the marker; the later k-space truncation averages it within a
voxel, so voids get their realistic size, shape and out-of-plane fading.

:class:`VoidKernel` precomputes the depth integral once per marker type as a cumulative sum
over depth, so the modulation for any out-of-plane offset is two look-ups.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from utmr.phantom.config import PhantomConfig

GAMMA_BAR_HZ_PER_T = 42.577478e6
PHASE_TOLERANCE_RAD = 0.04  # phase left at the edge of a kernel patch (then tapered to zero)


def dipole_strength_hz_mm3(radius_mm: float, susceptibility_ppm: float, field_strength_t: float) -> float:
    """``F`` (Hz mm^3) of a sphere of ``radius_mm`` with susceptibility difference ``susceptibility_ppm``."""
    return susceptibility_ppm * 1e-6 / 3.0 * GAMMA_BAR_HZ_PER_T * field_strength_t * radius_mm**3


def void_reach_mm(radius_mm: float, susceptibility_ppm: float, config: PhantomConfig) -> float:
    """In-plane distance (mm) from a sphere's centre out to which it visibly changes the image.

    The largest of the sphere itself, the distance at which the phase ``2 pi df t`` changes by
    pi across one voxel along B0 (``r^4 = 12 |F| t voxel``, the strong lobe
    ``|3 cos^2 - 1| = 2``) and the distance at which the read-out shift ``df / bandwidth`` is
    half a pixel (``r^3 = 4 |F| / bandwidth``).
    """
    strength = abs(dipole_strength_hz_mm3(radius_mm, susceptibility_ppm, config.field_strength_t))
    voxel = max(config.pixel_spacing_mm)
    dephasing = (12.0 * strength * config.dephasing_ms / 1000.0 * voxel) ** 0.25
    shift = (4.0 * strength / config.pixel_bandwidth_hz) ** (1.0 / 3.0)
    return max(float(radius_mm), dephasing, shift)


@dataclass(frozen=True)
class VoidKernel:
    """Depth-integrated complex signal modulation around one magnetised sphere.

    The patch is ``(2 half + 1)`` high-resolution pixels square, centred on the sphere. For a
    sphere at depth ``z`` (mm, relative to the slice centre), :meth:`modulation` returns the
    factor that multiplies the complex high-resolution signal (1 far from the sphere).
    """

    half: int
    reach_mm: float
    step_mm: float
    slice_thickness_mm: float
    cumulative: np.ndarray  # (nz + 1, P, P) complex64: integral over depth of (f - 1), mm

    def _integral(self, upper_mm: float) -> np.ndarray:
        position = (upper_mm + self.reach_mm) / self.step_mm
        n = self.cumulative.shape[0] - 1
        if position <= 0:
            return np.zeros(self.cumulative.shape[1:], dtype=np.complex64)
        if position >= n:
            return self.cumulative[n]
        k = int(position)
        w = np.float32(position - k)
        return self.cumulative[k] * (1 - w) + self.cumulative[k + 1] * w

    def modulation(self, z_mm: float) -> np.ndarray:
        """``(P, P)`` complex64 modulation for a sphere at depth ``z_mm`` from the slice centre."""
        half_t = self.slice_thickness_mm / 2.0
        delta = self._integral(half_t - z_mm) - self._integral(-half_t - z_mm)
        return (1.0 + delta / np.float32(self.slice_thickness_mm)).astype(np.complex64)

    @property
    def reaches_beyond_mm(self) -> float:
        """Depth offset beyond which the sphere leaves no trace in the slice."""
        return self.slice_thickness_mm / 2.0 + self.reach_mm


def _odd_fast_size(n: int) -> int:
    """The smallest odd number >= ``n`` whose prime factors are 3, 5 and 7 (fast FFT sizes)."""
    size = n if n % 2 else n + 1
    while True:
        m = size
        for p in (3, 5, 7):
            while m % p == 0:
                m //= p
        if m == 1:
            return size
        size += 2


def build_kernel(config: PhantomConfig, radius_mm: float, susceptibility_ppm: float) -> VoidKernel:
    """The :class:`VoidKernel` of a sphere under the acquisition of ``config``."""
    f = config.oversampling
    dy, dx = (s / f for s in config.pixel_spacing_mm)
    strength = dipole_strength_hz_mm3(radius_mm, susceptibility_ppm, config.field_strength_t)
    t = config.dephasing_ms / 1000.0
    bandwidth = config.pixel_bandwidth_hz
    reach_phase = (2.0 * 2.0 * np.pi * abs(strength) * t / PHASE_TOLERANCE_RAD) ** (1.0 / 3.0)
    reach_shift = (2.0 * abs(strength) / (bandwidth * 0.01)) ** (1.0 / 3.0)
    reach = float(np.clip(max(reach_phase, reach_shift, 4.0 * radius_mm), 3.0, 30.0))
    size = _odd_fast_size(2 * int(np.ceil(reach / min(dx, dy))) + 1)
    half = size // 2
    step = max(0.6 * min(dx, dy), reach / 64.0)  # depth step, mm
    nz = 2 * int(np.ceil(reach / step))
    reach = nz * step / 2.0

    # df is even in x and in depth: compute the quadrant x >= 0, depth >= 0 and mirror it.
    coords = np.arange(size) - half
    ry = (coords * dy).astype(np.float32)[None, :, None]
    rx = (np.arange(half + 1) * dx).astype(np.float32)[None, None, :]
    nz_half = nz // 2
    zeta = ((np.arange(nz_half) + 0.5) * step).astype(np.float32)[:, None, None]
    r2 = np.maximum(rx**2 + ry**2 + zeta**2, np.float32(1e-6))
    df = np.float32(strength) * (3.0 * ry**2 / r2 - 1.0) / r2**1.5
    shift_px = df * np.float32(f / bandwidth)  # displacement down the read-out (vertical) axis
    keep = (r2 >= radius_mm**2) & (np.abs(shift_px) < half / 2.0)
    shift_px = np.where(keep, shift_px, 0.0)
    phase = np.float32(-2.0 * np.pi * t) * df
    value_re = np.where(keep, np.cos(phase), 0.0)
    value_im = np.where(keep, np.sin(phase), 0.0)

    target = np.arange(size, dtype=np.float32)[None, :, None] + shift_px
    base = np.floor(target).astype(np.int64)
    frac = target - base
    width = half + 1
    layer = np.arange(nz_half)[:, None, None] * size * width
    col = np.arange(width)[None, None, :]
    total = nz_half * size * width
    splat = np.zeros(total, dtype=np.complex64)
    for offset, weight in ((0, 1.0 - frac), (1, frac)):
        row = base + offset
        valid = (row >= 0) & (row < size)
        index = (layer + np.clip(row, 0, size - 1) * width + col).ravel()
        w = np.where(valid, weight, 0.0).ravel()
        splat += np.bincount(index, weights=value_re.ravel() * w, minlength=total)
        splat += 1j * np.bincount(index, weights=value_im.ravel() * w, minlength=total)
    quadrant = splat.reshape(nz_half, size, width) - np.float32(1.0)
    half_depth = np.concatenate([quadrant[:, :, :0:-1], quadrant], axis=2)
    excess = np.concatenate([half_depth[::-1], half_depth], axis=0)
    nz = 2 * nz_half

    radius_px = np.hypot(*np.meshgrid(coords * dy, coords * dx, indexing="ij")) / reach
    taper = np.where(radius_px < 0.6, 1.0, np.cos(np.clip((radius_px - 0.6) / 0.4, 0, 1) * np.pi / 2) ** 2)
    cumulative = np.zeros((nz + 1, size, size), dtype=np.complex64)
    excess *= (taper * step).astype(np.float32)
    np.cumsum(excess, axis=0, out=cumulative[1:])

    return VoidKernel(half, reach, step, config.slice_thickness_mm, cumulative)


def subpixel_shift(modulation: np.ndarray, dy: float, dx: float) -> np.ndarray:
    """``modulation`` moved by ``(dy, dx)`` high-resolution pixels (|d| <= 0.5), band-limited."""
    if dy == 0.0 and dx == 0.0:
        return modulation
    size = modulation.shape[0]
    k = np.fft.fftfreq(size).astype(np.float32)
    ramp_y = np.exp(np.complex64(-2j * np.pi * dy) * k)[:, None]
    ramp_x = np.exp(np.complex64(-2j * np.pi * dx) * k)[None, :]
    spectrum = sfft.fft2(modulation - np.complex64(1.0), workers=1) * ramp_y * ramp_x
    return sfft.ifft2(spectrum, workers=1) + np.complex64(1.0)


def apply_spheres(image_hr: np.ndarray, kernel: VoidKernel, centres_hr: np.ndarray, depths_mm: np.ndarray) -> None:
    """Multiply ``image_hr`` (complex, in place) by the kernel's modulation at each sphere.

    ``centres_hr`` is ``(k, 2)`` [x, y] in high-resolution pixel coordinates; ``depths_mm`` the
    depth of each sphere from the slice centre. Spheres beyond the kernel's reach are skipped.
    """
    rows, cols = image_hr.shape
    h = kernel.half
    for (cx, cy), z in zip(np.asarray(centres_hr, dtype=float), np.asarray(depths_mm, dtype=float)):
        if abs(z) >= kernel.reaches_beyond_mm:
            continue
        ix, iy = int(np.round(cx)), int(np.round(cy))
        r0, r1, c0, c1 = iy - h, iy + h + 1, ix - h, ix + h + 1
        if r1 <= 0 or c1 <= 0 or r0 >= rows or c0 >= cols:
            continue
        m = subpixel_shift(kernel.modulation(float(z)), cy - iy, cx - ix)
        pr0, pc0 = max(0, -r0), max(0, -c0)
        pr1, pc1 = m.shape[0] - max(0, r1 - rows), m.shape[1] - max(0, c1 - cols)
        image_hr[max(r0, 0):min(r1, rows), max(c0, 0):min(c1, cols)] *= m[pr0:pr1, pc0:pc1]
