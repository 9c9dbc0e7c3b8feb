"""Marker candidates from motion: this frame darker than the frames before it.

The wire moves while the scene stays put, so a marker's void is dark now where the previous
frames were bright. The background is the brightest of the recent frames at each pixel (a void
that has moved on no longer darkens it); the difference ``blur(background) - blur(frame)``
(Gaussian blurs of ``sigma_px``) is in units of its robust spread over the lumen (1.4826 x the
median absolute deviation about its median, on the mask shrunk by 3 px). Its local maxima above
a threshold are candidates. Unlike a test on the frame alone, this finds a void that touches the
wall, where the frame is dark anyway, and it does not fire on what stays put (air bubbles,
clips, the wall itself); :func:`static_markers` uses that to tell such spots among the markers.
A marker that holds still for as many frames as the background spans fades from it; the other
detectors and the tracking stage still see it.

Conventions as in :mod:`.markers`: a point is ``[x, y]`` in px (x = column, y = row), the
centre of the top-left pixel is ``(0.0, 0.0)``; ``roi`` is ``(x0, y0, x1, y1)``, end excluded.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from utmr.pipeline.dog import VOID_REACH_PX, _interior, robust_centre_and_spread
from utmr.pipeline.markers import Candidates, _clip_roi, _parabolic_offsets, checked_mask, plateau_peaks
from utmr.pipeline.windows import square_offsets

MOTION_SOURCE = -3
"""``Candidates.source`` value of a candidate found by :func:`detect_motion`."""

SPREAD_FLOOR = 0.5
"""The darkening's spread (its noise) is taken as at least this many gray levels: a frame whose
lumen is saturated or nearly noise-free does not turn its smallest changes into peaks."""


def background(frames: Sequence[np.ndarray]) -> np.ndarray:
    """The brightest value of ``frames`` (equal-shaped 2-D arrays) at each pixel, a new array
    of their type."""
    if not len(frames):
        raise ValueError("a background needs at least one frame")
    out = np.array(frames[0], copy=True)
    for frame in frames[1:]:
        np.maximum(out, frame, out=out)
    return out


@dataclass(frozen=True)
class Motion:
    """What :func:`detect_motion` found: the ``candidates``, and the darkening map it searched
    (``darkening``, float32, in noise units, 0 where nothing changed; ``None`` when the search
    area was empty) whose top-left pixel is ``origin`` ``(x, y)`` in the frame."""

    candidates: Candidates
    darkening: np.ndarray | None = None
    origin: tuple[int, int] = (0, 0)

    @functools.cached_property
    def _near(self) -> np.ndarray:
        """The darkening's largest value within one pixel (3 x 3), computed once."""
        return cv2.dilate(self.darkening, np.ones((3, 3), np.uint8))

    def at(self, xy: np.ndarray) -> np.ndarray:
        """The largest darkening (noise units) within one pixel (3 x 3) of each point ``xy``
        ((m, 2) [x, y] px); NaN outside the map."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        out = np.full(len(xy), np.nan)
        if self.darkening is None or not len(xy):
            return out
        near = self._near
        col = np.floor(xy[:, 0] + 0.5).astype(np.intp) - self.origin[0]
        row = np.floor(xy[:, 1] + 0.5).astype(np.intp) - self.origin[1]
        inside = (col >= 0) & (col < near.shape[1]) & (row >= 0) & (row < near.shape[0])
        out[inside] = near[row[inside], col[inside]]
        return out


def static_markers(darkening: np.ndarray, *, below: float, moved: float) -> np.ndarray:
    """Which markers stayed put while the wire moved, from each one's ``darkening`` ((m,),
    noise units, :meth:`Motion.at`; NaN: not known): those darkened less than ``below`` when at
    least two markers, and at least half of those known, darkened by ``moved`` or more (so a
    wire holding still drops nothing). (m,) bool."""
    d = np.asarray(darkening, np.float64)
    known = np.isfinite(d)
    moving = int(np.count_nonzero(d[known] >= moved))
    if moving < 2 or 2 * moving < int(np.count_nonzero(known)):
        return np.zeros(len(d), bool)
    return known & (d < below)


def detect_motion(image: np.ndarray, frames: Sequence[np.ndarray], *, threshold: float, sigma_px: float = 1.0,
                  min_separation_px: int = 2, search_margin_px: int = 2, roi=None,
                  mask: np.ndarray | None = None) -> Motion:
    """Dark spots of ``image`` that the recent ``frames`` (each of ``image``'s shape, before it
    in time) did not have: local maxima of ``blur(background(frames)) - blur(image)`` in noise
    units (see the module docstring) of at least ``threshold``.

    ``sigma_px`` is the blurs' standard deviation in px; ``min_separation_px`` (>= 1) the
    half-side in px of the square in which a peak must be the largest; ``roi`` limits where
    centres may lie; ``mask`` (rows, cols) bool, when given, is the lumen: candidates whose
    pixel is more than ``search_margin_px`` px (int, >= 0) outside it are dropped, and the noise
    is measured inside it (over the whole window searched, ``roi`` grown by the blur's reach,
    without one or when its interior is too small; at least :data:`SPREAD_FLOOR` gray levels).
    Centres are refined by a parabola through each peak and its neighbours along x and y (by up
    to half a pixel, so a centre may lie that much outside ``roi``). The score is the darkening
    relative to the background's blurred level, clipped to [0, 1]; the size (px) the diameter
    of a disc as large as the pixels within 4 px whose difference is at least half the peak's.
    Returns them with the darkening map (:class:`Motion`).
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {img.shape}")
    if not len(frames):
        raise ValueError("motion needs at least one previous frame")
    if any(np.shape(f) != img.shape for f in frames):
        raise ValueError(f"previous frames must have the image's shape {img.shape}")
    if not sigma_px > 0:
        raise ValueError(f"sigma_px must be positive, got {sigma_px}")
    if int(min_separation_px) < 1:
        raise ValueError(f"min_separation_px must be at least 1, got {min_separation_px}")
    if int(search_margin_px) < 0:
        raise ValueError(f"search_margin_px must be at least 0, got {search_margin_px}")
    m = checked_mask(mask, img.shape)
    x0, y0, x1, y1 = _clip_roi(roi, img.shape)
    if x1 <= x0 or y1 <= y0:
        return Motion(Candidates.empty())
    pad = max(int(np.ceil(3.0 * sigma_px)) + 1, int(min_separation_px))  # the peak test sees its whole square
    cx0, cy0 = max(x0 - pad, 0), max(y0 - pad, 0)
    cx1, cy1 = min(x1 + pad, img.shape[1]), min(y1 + pad, img.shape[0])
    window = (slice(cy0, cy1), slice(cx0, cx1))
    bright = background([np.asarray(f)[window] for f in frames])
    # blur(background) - blur(frame), as one blur of the difference
    difference = _blur(np.subtract(bright, img[window], dtype=np.float32), sigma_px)
    lumen = None if m is None else np.ascontiguousarray(m[window])
    centre, spread = robust_centre_and_spread(difference, _interior(lumen), floor=SPREAD_FLOOR)
    difference -= np.float32(centre)
    difference /= np.float32(spread)  # noise units, 0 where nothing changed
    side = 2 * int(min_separation_px) + 1
    peaks = (difference >= cv2.dilate(difference, np.ones((side, side), np.uint8))) & (difference >= threshold)
    inner = np.zeros_like(peaks)
    inner[y0 - cy0:y1 - cy0, x0 - cx0:x1 - cx0] = True
    peaks &= inner
    if lumen is not None:
        reach = 2 * int(search_margin_px) + 1
        peaks &= cv2.dilate(lumen.view(np.uint8), np.ones((reach, reach), np.uint8)).view(bool)
    flat = plateau_peaks(peaks)
    if flat.size == 0:
        return Motion(Candidates.empty(), difference, (cx0, cy0))
    ys, xs = np.divmod(flat, difference.shape[1])
    dx, dy = _parabolic_offsets(difference, ys, xs)
    xy = np.column_stack([xs + dx + cx0, ys + dy + cy0]).astype(np.float64)
    darkening = difference[ys, xs].astype(np.float64) * spread + centre
    score = np.clip(darkening / np.maximum(_blurred_at(bright, ys, xs, sigma_px), 1.0), 0.0, 1.0)
    found = Candidates(xy=xy, score=score, source=np.full(len(xy), MOTION_SOURCE, int),
                       size_px=_spot_diameter(difference, ys, xs))
    return Motion(found, difference, (cx0, cy0))


def _blur(image: np.ndarray, sigma_px: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), float(sigma_px), borderType=cv2.BORDER_REPLICATE)


def _blurred_at(image: np.ndarray, ys: np.ndarray, xs: np.ndarray, sigma_px: float) -> np.ndarray:
    """``_blur(image, sigma_px)`` (float64) at the pixels (ys, xs) only: the same separable
    kernel, the border replicated."""
    kernel, d = _kernel(float(sigma_px))
    rows = np.clip(ys[:, None] + d, 0, image.shape[0] - 1)
    cols = np.clip(xs[:, None] + d, 0, image.shape[1] - 1)
    patches = image[rows[:, :, None], cols[:, None, :]]  # (n, rows, cols)
    return (patches @ kernel) @ kernel


@functools.lru_cache(maxsize=8)
def _kernel(sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """The 1-D kernel ``cv2.GaussianBlur`` uses for a float image and ``sigma_px`` (float64,
    its side ``round(8 sigma + 1)``, made odd) and its offsets from the centre."""
    kernel = cv2.getGaussianKernel(int(round(sigma_px * 4 * 2 + 1)) | 1, sigma_px, cv2.CV_64F).ravel()
    half = len(kernel) // 2
    offsets = np.arange(-half, half + 1)
    for a in (kernel, offsets):
        a.flags.writeable = False
    return kernel, offsets


def _spot_diameter(z: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Per peak (ys, xs) of ``z`` (0 where nothing changed): the diameter in px of the disc
    with the area of the pixels within :data:`VOID_REACH_PX` px whose value is at least half
    the peak's."""
    half = VOID_REACH_PX
    dx, dy = square_offsets(half)[:2]
    near = dx * dx + dy * dy <= half * half
    dx, dy = dx[near], dy[near]
    rows = np.clip(ys[:, None] + dy[None, :], 0, z.shape[0] - 1)
    cols = np.clip(xs[:, None] + dx[None, :], 0, z.shape[1] - 1)
    area = (z[rows, cols] >= 0.5 * z[ys, xs][:, None]).sum(axis=1)
    return 2.0 * np.sqrt(area / np.pi)
