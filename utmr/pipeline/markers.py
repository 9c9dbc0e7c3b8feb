"""Stage 7: marker candidates from template matching and from blob detection.

Markers are dark signal voids (a few pixels across) in the bright lumen. Two detectors look for
them and both keep every candidate they find, with a score; stage 8 (:mod:`.grouping`) merges
candidates that belong to one marker.

Conventions: a point is ``[x, y]`` in pixels of the native matrix (x = column, y = row), the
centre of the top-left pixel is ``(0.0, 0.0)``. A region of interest ``roi`` is
``(x0, y0, x1, y1)`` in whole pixels with the end excluded, like a slice:
pixels ``x0 <= x < x1``, ``y0 <= y < y1``; :func:`mask_bbox` returns one.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from utmr.atomic import atomic_write_bytes, refuse_existing
from utmr.errors import UtmrError
from utmr.pipeline.windows import square_indices, square_offsets

BLOB_SOURCE = -1
"""``Candidates.source`` value of a candidate found by :func:`detect_blobs`."""

_NMS_KERNEL = np.ones((3, 3), np.uint8)
_DIRECT_MAX_AREA = 121
SCREEN_SLACK = 1e-4
"""Added to the screening bound of :func:`_screened` (far more than the float32 rounding of a
correlation)."""


@dataclass(frozen=True)
class Candidates:
    """Marker candidates of one frame.

    ``xy`` (n, 2) float64 sub-pixel positions ``[x, y]`` in px; ``score`` (n,) float64, higher
    is more marker-like (template: normalised correlation in [-1, 1]; blob: void depth relative
    to its surroundings in [0, 1]); ``source`` (n,) int, the template index 0..3 or
    :data:`BLOB_SOURCE` (-1) for a blob; ``size_px`` (n,) float64 estimated void diameter in px.
    """

    xy: np.ndarray
    score: np.ndarray
    source: np.ndarray
    size_px: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.score)
        if self.xy.shape != (n, 2) or self.source.shape != (n,) or self.size_px.shape != (n,):
            raise ValueError(
                f"Candidates arrays disagree: xy {self.xy.shape}, score {self.score.shape}, "
                f"source {self.source.shape}, size_px {self.size_px.shape}"
            )

    def __len__(self) -> int:
        return len(self.score)

    @staticmethod
    def empty() -> Candidates:
        """No candidates."""
        return Candidates(
            xy=np.zeros((0, 2)), score=np.zeros(0), source=np.zeros(0, int), size_px=np.zeros(0)
        )

    @staticmethod
    def concat(*cands: Candidates) -> Candidates:
        """All candidates of ``cands``, in the order given."""
        if not cands:
            return Candidates.empty()
        return Candidates(
            xy=np.concatenate([c.xy for c in cands]).reshape(-1, 2),
            score=np.concatenate([c.score for c in cands]),
            source=np.concatenate([c.source for c in cands]).astype(int),
            size_px=np.concatenate([c.size_px for c in cands]),
        )


def mask_bbox(mask: np.ndarray, margin_px: int = 0) -> tuple[int, int, int, int] | None:
    """Bounding box ``(x0, y0, x1, y1)`` (end excluded) of the True pixels of ``mask``.

    Grown by ``margin_px`` pixels on every side and clipped to the image. None if the mask is
    empty.
    """
    m = np.asarray(mask)
    x, y, bw, bh = cv2.boundingRect(m.view(np.uint8) if m.dtype == bool else (m != 0).view(np.uint8))
    if bw == 0:
        return None
    return grown_box((x, y, x + bw, y + bh), margin_px, m.shape)


def grown_box(box: tuple[int, int, int, int], margin_px: int, shape) -> tuple[int, int, int, int]:
    """``box`` ``(x0, y0, x1, y1)`` (end excluded) grown by ``margin_px`` on every side and
    clipped to an image of ``shape`` (rows, cols)."""
    x0, y0, x1, y1 = box
    h, w = shape
    return max(x0 - margin_px, 0), max(y0 - margin_px, 0), min(x1 + margin_px, w), min(y1 + margin_px, h)


def checked_mask(mask, shape) -> np.ndarray | None:
    """``mask`` as a bool array of ``shape`` (None stays None); ValueError if its shape differs."""
    if mask is None:
        return None
    m = np.asarray(mask, bool)
    if m.shape != tuple(shape):
        raise ValueError(f"mask shape {m.shape} differs from image shape {tuple(shape)}")
    return m


def plateau_peaks(peaks: np.ndarray) -> np.ndarray:
    """Flat indices, ascending, of the True pixels of ``peaks`` (2-D bool), one per 8-connected
    group (its first pixel in row order): a plateau of equal maxima gives one candidate. When
    no two pixels can touch, each is its own group and the labelling is skipped."""
    flat = np.flatnonzero(peaks)
    if flat.size < 2 or not _may_touch(flat, peaks.shape[1]):
        return flat
    _, labels = cv2.connectedComponents(peaks.view(np.uint8), connectivity=8)
    return np.sort(flat[np.unique(labels.ravel()[flat], return_index=True)[1]])


def _may_touch(flat: np.ndarray, w: int) -> bool:
    """Whether any two of the pixels ``flat`` (ascending flat indices into rows of ``w`` px) may
    be 8-neighbours: a later pixel at +1 or at +w-1 .. +w+1 of one (never False for two that
    touch; also True for some that do not, across a row's end)."""
    ends = np.searchsorted(flat, flat[:, None] + np.array([1, 2, w - 1, w + 2]))
    return bool((ends[:, 1::2] > ends[:, ::2]).any())


def _clip_roi(roi, shape) -> tuple[int, int, int, int]:
    h, w = shape
    if roi is None:
        return 0, 0, w, h
    x0, y0, x1, y1 = (int(v) for v in roi)
    return max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)


def _template_void_diameter(template: np.ndarray) -> float:
    """Diameter in px of the disc with the area of the template's darker-than-midway pixels."""
    t = template.astype(np.float64)
    lo, hi = float(t.min()), float(t.max())
    area = np.count_nonzero(t < 0.5 * (lo + hi))
    return float(2.0 * np.sqrt(area / np.pi))


@dataclass(frozen=True)
class _Template:
    """A template ready for :func:`_ncc`: ``t`` the float32 pixels, ``tz`` the same minus their
    mean, ``scale`` the sum of ``tz``² times the pixel count, ``void_px`` the diameter of its
    dark void (:func:`_template_void_diameter`), ``flat`` whether all its pixels are equal."""

    t: np.ndarray
    tz: np.ndarray
    scale: float
    void_px: float
    flat: bool


def _prepared(template: np.ndarray) -> _Template:
    """:class:`_Template` of a 2-D array, cached by its pixels (the chain passes the same
    templates every frame)."""
    t = np.asarray(template)
    return _prepared_from(t.tobytes(), t.shape, t.dtype.str)


@functools.lru_cache(maxsize=64)
def _prepared_from(data: bytes, shape: tuple[int, ...], dtype: str) -> _Template:
    t = np.frombuffer(data, dtype).reshape(shape).astype(np.float32)
    tz = t - t.mean()
    th, tw = t.shape
    for a in (t, tz):
        a.flags.writeable = False
    return _Template(t=t, tz=tz, scale=float((tz * tz).sum()) * th * tw, void_px=_template_void_diameter(t),
                     flat=float(t.max()) == float(t.min()))


_STEPS = np.array([-1, 0, 1])
"""Offsets (px) of a pixel's 3 x 3 neighbourhood along one axis."""

_CROSS = np.array([[3, 4, 5], [1, 4, 7]])
"""Positions in a flattened 3 x 3 neighbourhood of the lines through its centre along x and y."""


def _neighbourhoods(r: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3, 3) values of ``r`` around the pixels (ys, xs), edge pixels replicated
    (``[k, 1 + i, 1 + j]`` is ``r`` at row ``ys[k] + i``, column ``xs[k] + j``, i and j in
    -1..1 px), and (n, 2) bool: whether each pixel lies off the border of ``r`` along x, along y."""
    h, w = r.shape
    reach = np.array((xs, ys)).T[:, :, None] + _STEPS
    clamped = np.minimum(np.maximum(reach, 0), np.array(((w - 1,), (h - 1,))))
    around = r[clamped[:, 1, :, None], clamped[:, 0, None, :]]
    return around, clamped[:, :, 2] - clamped[:, :, 0] == 2


def _parabolic_offsets(r: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel (dx, dy) of the peaks (ys, xs) of ``r`` (0 on the border of ``r``)."""
    off = _vertex_offsets(*_neighbourhoods(r, ys, xs))
    return off[:, 0], off[:, 1]


def _vertex_offsets(around: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(n, 2) offsets ``[dx, dy]`` in [-0.5, 0.5] px of the vertices of the parabolas through
    each centre of ``around`` (:func:`_neighbourhoods`) and its neighbours along x and along y
    (0 where ``inner`` is False or the values do not curve down)."""
    lines = around.reshape(-1, 9)[:, _CROSS]
    left, centre, right = lines[:, :, 0], lines[:, :, 1], lines[:, :, 2]
    curv = left - 2.0 * centre + right
    ok = inner & (curv < 0)
    off = 0.5 * (left - right) / np.where(ok, curv, -1.0)
    return np.minimum(np.maximum(np.where(ok, off, 0.0), -0.5), 0.5)


def normalised_correlation(image: np.ndarray, template: np.ndarray) -> np.ndarray:
    """Zero-mean normalised cross-correlation of ``template`` at every full overlap with ``image``.

    The same numbers as ``cv2.matchTemplate(..., TM_CCOEFF_NORMED)`` (output shape
    ``(rows - th + 1, cols - tw + 1)``, entry ``[i, j]`` for the template's top-left corner at
    pixel ``(j, i)``), computed with one ``cv2.filter2D`` and two box filters, which is faster
    than ``cv2.matchTemplate`` for templates of up to 11 x 11 px (larger ones, for which
    ``filter2D`` would switch to a DFT, go to ``cv2.matchTemplate``). Windows whose variance
    is negligible (below 1e-6 of the largest window variance, or zero) get 0.
    """
    return _ncc(np.asarray(image, np.float32), _prepared(np.asarray(template, np.float32)), {})


def _window_stats(img: np.ndarray, shape: tuple[int, int], stats: dict) -> tuple[np.ndarray, np.ndarray]:
    """The variance of ``img`` (float32) in every full window of ``shape`` (rows, cols), floored
    at 1e-6 of the largest, and where it was below that floor (flat windows); kept in ``stats``
    per shape for further templates on the same ``img``."""
    if shape not in stats:
        th, tw = shape
        rows, cols = img.shape[0] - th + 1, img.shape[1] - tw + 1
        mean = cv2.boxFilter(img, cv2.CV_32F, (tw, th), borderType=cv2.BORDER_REPLICATE)
        sq = cv2.sqrBoxFilter(img, cv2.CV_32F, (tw, th), borderType=cv2.BORDER_REPLICATE)
        window = (slice(th // 2, th // 2 + rows), slice(tw // 2, tw // 2 + cols))
        var = cv2.subtract(sq[window], cv2.multiply(mean[window], mean[window]))
        floor = max(float(var.max()) * 1e-6, float(np.finfo(np.float32).tiny))
        stats[shape] = (cv2.max(var, floor), var <= floor)
    return stats[shape]


def _ncc(img: np.ndarray, template: _Template, stats: dict) -> np.ndarray:
    """:func:`normalised_correlation` of a float32 ``img``; ``stats`` keeps the local window
    statistics per template size for further templates on the same ``img``."""
    t = template.t
    th, tw = t.shape
    if th * tw > _DIRECT_MAX_AREA:
        return cv2.matchTemplate(img, t, cv2.TM_CCOEFF_NORMED)
    var, flat = _window_stats(img, (th, tw), stats)
    rows, cols = var.shape
    corr = cv2.filter2D(img, cv2.CV_32F, template.tz, borderType=cv2.BORDER_REPLICATE)
    corr = corr[th // 2 : th // 2 + rows, tw // 2 : tw // 2 + cols]
    r = cv2.divide(corr, cv2.sqrt(var * np.float32(template.scale)))
    r[flat] = 0.0
    return r


@dataclass(frozen=True)
class _Screen:
    """Same-sized templates screened together (:func:`_screened`): ``u`` the mean of their
    zero-mean pixels each scaled to unit norm (its own norm at most 1), ``spread`` the largest
    norm of one of those minus ``u``, ``tz`` (pixels, k) their zero-mean pixels as columns,
    ``scale`` (k,) their :attr:`_Template.scale`."""

    u: np.ndarray
    spread: float
    tz: np.ndarray
    scale: np.ndarray


def _screen(group: list[_Template]) -> _Screen:
    """:class:`_Screen` of ``group``, cached by the templates' zero-mean pixels and scales."""
    return _screen_from(tuple(t.tz.tobytes() for t in group), tuple(t.scale for t in group), group[0].t.shape)


@functools.lru_cache(maxsize=16)
def _screen_from(data: tuple[bytes, ...], scales: tuple[float, ...], shape: tuple[int, int]) -> _Screen:
    zero_mean = [np.frombuffer(d, np.float32).reshape(shape) for d in data]
    unit = np.stack([z / np.sqrt(float((z * z).sum())) for z in zero_mean])
    u = unit.mean(axis=0).astype(np.float32)
    spread = max(float(np.sqrt(((a - u) ** 2).sum())) for a in unit)
    tz = np.stack([z.ravel() for z in zero_mean], axis=1)
    scale = np.array(scales, np.float32)
    for a in (u, tz, scale):
        a.flags.writeable = False
    return _Screen(u=u, spread=spread, tz=tz, scale=scale)


def _screened(img: np.ndarray, group: list[_Template], threshold: float, stats: dict) -> list[np.ndarray]:
    """:func:`_ncc` of each of the same-sized templates of ``group`` on ``img`` (float32),
    computed only where a template of the group can reach ``threshold`` and next to the pixels
    where one does (``-inf`` elsewhere): enough for the peaks at or above ``threshold`` and for
    their neighbours (flat windows count as 0, as in :func:`_ncc`).

    With ``a`` a template's zero-mean pixels scaled to unit norm and ``u`` the group's mean of
    them, a window's correlation is its dot product with ``u`` plus that with ``a - u``, over
    its own norm; so it is at most the correlation with ``u`` (one ``cv2.filter2D``) plus the
    norm of ``a - u`` (Cauchy-Schwarz). Where that bound reaches ``threshold``, the exact
    correlations of the whole group come from the windows' pixels (one matrix product; equal to
    :func:`_ncc`'s to float32 rounding)."""
    screen = _screen(group)
    th, tw = group[0].t.shape
    var, flat = _window_stats(img, (th, tw), stats)
    rows, cols = var.shape
    along_u = cv2.filter2D(img, cv2.CV_32F, screen.u, borderType=cv2.BORDER_REPLICATE)
    along_u = along_u[th // 2 : th // 2 + rows, tw // 2 : tw // 2 + cols]
    bound = cv2.divide(along_u, cv2.sqrt(var * np.float32(th * tw)))
    reach = (bound >= np.float32(threshold - screen.spread - SCREEN_SLACK)).view(np.uint8)
    if threshold <= 0.0:  # flat windows correlate 0, which reaches such a threshold whatever the bound
        reach |= flat.view(np.uint8)
    maps = np.full((len(group), rows, cols), -np.inf, np.float32)
    xs, ys = _nonzero_xy(reach)
    if not len(xs):
        return list(maps)
    values = _exact(img, var, flat, screen, xs, ys, th, tw)
    high = values.max(axis=1) >= threshold
    if high.any():  # the neighbours of pixels at or above the threshold, for the peaks' parabolas
        around = np.zeros_like(reach)
        around[ys[high], xs[high]] = 1
        more_x, more_y = _nonzero_xy(cv2.dilate(around, _NMS_KERNEL) & (1 - reach))
        if len(more_x):
            xs, ys = np.concatenate([xs, more_x]), np.concatenate([ys, more_y])
            values = np.concatenate([values, _exact(img, var, flat, screen, more_x, more_y, th, tw)])
    maps[:, ys, xs] = values.T
    return list(maps)


def _nonzero_xy(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns and rows (intp) of the nonzero pixels of a 2-D uint8 ``image``."""
    found = cv2.findNonZero(image)
    if found is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    xs, ys = found.reshape(-1, 2).T.astype(np.intp)
    return xs, ys


def _exact(img: np.ndarray, var: np.ndarray, flat: np.ndarray, screen: _Screen, xs: np.ndarray, ys: np.ndarray,
           th: int, tw: int) -> np.ndarray:
    """(n, k) correlations of the screened templates with the ``th`` x ``tw`` windows of
    ``img`` whose top-left corners are (xs, ys), as :func:`_ncc` gives them (0 on flat
    windows)."""
    windows = np.take(img.ravel(), (ys * img.shape[1] + xs)[:, None] + _window_offsets(th, tw, img.shape[1]))
    values = (windows @ screen.tz) / np.sqrt(var[ys, xs][:, None] * screen.scale[None, :])
    values[flat[ys, xs]] = 0.0
    return values


@functools.lru_cache(maxsize=16)
def _window_offsets(th: int, tw: int, width: int) -> np.ndarray:
    """Flat index offsets (th * tw,) of a ``th`` x ``tw`` window's pixels, row by row, from
    its top-left pixel in an image ``width`` px wide (cached; read-only)."""
    offsets = (np.arange(th)[:, None] * width + np.arange(tw)[None, :]).ravel()
    offsets.flags.writeable = False
    return offsets


def match_templates(
    image: np.ndarray, templates, *, threshold: float, roi=None, refine: bool = False, mask=None
) -> Candidates:
    """Candidates where a template matches with normalised correlation >= ``threshold``.

    ``image`` (rows, cols) uint8 or float; ``templates`` a sequence of 2-D arrays with odd
    sides (see :func:`cut_template`); ``threshold`` in [-1, 1]; ``roi`` ``(x0, y0, x1, y1)``
    (end excluded) limits where template centres may lie (None: the whole image).

    Computes the TM_CCOEFF_NORMED correlation (:func:`normalised_correlation`) on the ROI
    only (grown by half a template; for two or more templates of one size only where one can
    reach ``threshold``, see :func:`_screened`), keeps local maxima of the correlation (3 x 3
    dilate-and-compare) and refines each with a parabola through its neighbours along x and
    along y. A candidate's position is the template's centre pixel at
    the refined peak, its score the correlation there, its size the diameter of the
    template's dark void. With ``refine``, each position is then moved to the centroid of the
    void under it (:func:`refine_dark_centroid` with that size and ``mask``, the lumen, if
    given), so that the result no longer depends on how well the template was centred when it
    was cut; the score stays the correlation.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {img.shape}")
    x0, y0, x1, y1 = _clip_roi(roi, img.shape)
    prepared = []
    for index, template in enumerate(templates):
        t = np.asarray(template)
        if t.ndim != 2 or t.shape[0] % 2 == 0 or t.shape[1] % 2 == 0:
            raise ValueError(f"template {index}: sides must be odd, got shape {t.shape}")
        prepared.append(_prepared(t))
        if prepared[-1].flat:
            raise ValueError(f"template {index} is flat (all pixels equal)")
    maps = _correlation_maps(img, prepared, (x0, y0, x1, y1), float(threshold))
    found = []
    for index, template in enumerate(prepared):
        if index not in maps:
            continue
        r, cx0, cy0 = maps[index]
        hy, hx = template.t.shape[0] // 2, template.t.shape[1] // 2
        high = r >= threshold
        if not high.any():
            continue
        flat = np.flatnonzero((r >= cv2.dilate(r, _NMS_KERNEL)) & high)
        if flat.size == 0:
            continue
        ys, xs = np.divmod(flat, r.shape[1])
        dx, dy = _parabolic_offsets(r, ys, xs)
        px = cx0 + hx + xs + dx
        py = cy0 + hy + ys + dy
        inside = (px >= x0 - 0.5) & (px < x1 - 0.5) & (py >= y0 - 0.5) & (py < y1 - 0.5)
        n = int(inside.sum())
        found.append(
            Candidates(
                xy=np.column_stack([px[inside], py[inside]]).astype(np.float64),
                score=np.clip(r[ys, xs][inside].astype(np.float64), -1.0, 1.0),
                source=np.full(n, index, int),
                size_px=np.full(n, template.void_px),
            )
        )
    if not found:
        return Candidates.empty()
    out = Candidates.concat(*found)
    if refine and len(out):
        m = None if mask is None else np.asarray(mask, bool)
        xy, _, _ = _refine(np.asarray(image), out.xy, 0.5 * out.size_px[:, None], m, 2)
        out = Candidates(xy=xy, score=out.score, source=out.source, size_px=out.size_px)
    return out


def _correlation_maps(img: np.ndarray, templates: list[_Template], roi: tuple[int, int, int, int],
                      threshold: float) -> dict[int, tuple[np.ndarray, int, int]]:
    """Per template index: its correlation map over the ``roi`` of ``img`` grown by half the
    template (:func:`_ncc`, or :func:`_screened` for two or more templates of one size up to
    :data:`_DIRECT_MAX_AREA` px), with the top-left corner ``(cx0, cy0)`` of that crop; a
    template for which the crop is too small has none."""
    x0, y0, x1, y1 = roi
    by_shape: dict[tuple[int, int], list[int]] = {}
    for index, template in enumerate(templates):
        by_shape.setdefault(template.t.shape, []).append(index)
    maps = {}
    for (th, tw), indices in by_shape.items():
        hy, hx = th // 2, tw // 2
        cx0, cy0 = max(x0 - hx, 0), max(y0 - hy, 0)
        cx1, cy1 = min(x1 + hx, img.shape[1]), min(y1 + hy, img.shape[0])
        if cx1 - cx0 < tw or cy1 - cy0 < th:
            continue
        crop = img[cy0:cy1, cx0:cx1].astype(np.float32)
        stats: dict = {}
        if len(indices) > 1 and th * tw <= _DIRECT_MAX_AREA:
            group = _screened(crop, [templates[i] for i in indices], threshold, stats)
        else:
            group = [_ncc(crop, templates[i], stats) for i in indices]
        maps.update({i: (r, cx0, cy0) for i, r in zip(indices, group)})
    return maps


def _refine(img: np.ndarray, xy: np.ndarray, radius: np.ndarray, mask: np.ndarray | None, iterations: int):
    """Work of :func:`refine_dark_centroid`; also returns the fraction of lumen pixels in
    each void's ring (1 without a mask). Every pixel of a square around each start is read
    at once (n voids x the square's pixels); sums over it are reductions and matrix products."""
    half = int(np.ceil(radius.max() + 3.5)) + 2
    fdx, fdy, fd = square_offsets(half)[2:]
    start = np.floor(xy + 0.5)
    flat = square_indices(img.shape, start.astype(np.intp), half)
    vals = img.ravel()[flat].astype(np.float64)
    off = start - xy  # offset of the start pixel from the point
    fx = off[:, :1] + fdx
    fy = off[:, 1:] + fdy
    d2 = fx * fx + fy * fy
    r_in2 = (radius + 0.25) ** 2
    ring = (d2 >= (radius + 2.0) ** 2) & (d2 <= (radius + 3.5) ** 2)
    n_all = ring.sum(axis=1)
    near = d2 <= r_in2
    lumen = None
    if mask is not None:
        lumen = mask.ravel()[flat]
        ring &= lumen
        near_lumen = near & lumen
    else:
        near_lumen = near
    n_ring = ring.sum(axis=1)
    level = np.add.reduce(vals, axis=1, where=ring) / np.maximum(n_ring, 1)
    core = np.minimum.reduce(vals, axis=1, where=near_lumen, initial=np.inf)
    depth = np.maximum(level - core, 0.0)
    depth[(n_ring == 0) | ~np.isfinite(core)] = 0.0
    dark = np.maximum((level - 0.4 * depth)[:, None] - vals, 0.0)
    if lumen is not None:
        dark *= lumen
    live = depth > 0
    shift = np.zeros_like(xy)
    weight = dark * near
    for it in range(max(int(iterations), 1)):
        if it:
            ux = fx - shift[:, :1]
            uy = fy - shift[:, 1:]
            weight = dark * (ux * ux + uy * uy <= r_in2)
        total = weight.sum(axis=1)
        ok = (total > 0) & live
        # sum of weight * (f - shift) along x and y, with f = off + the square's offsets
        step = weight @ fd + (off - shift) * total[:, None]
        shift = shift + np.where(ok[:, None], step / np.where(ok, total, 1.0)[:, None], 0.0)
    score = np.minimum(depth / np.maximum(level, 1e-12), 1.0)
    return xy + shift, score, n_ring / np.maximum(n_all, 1)


def refine_dark_centroid(
    image: np.ndarray, xy: np.ndarray, size_px: np.ndarray, *, mask: np.ndarray | None = None,
    iterations: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel centres and depth scores of dark voids near ``xy``.

    ``image`` (rows, cols); ``xy`` (n, 2) starting positions in px; ``size_px`` (n,) void
    diameters in px; ``mask`` (rows, cols) bool lumen, when given, limits every sum below to
    lumen pixels, so that the dark outside of a vessel next to a void neither lowers the
    surroundings' level nor pulls the centre. With ``r = size / 2`` and ``d`` a pixel's
    distance from the start: the surroundings' level is the mean of the ring
    ``r + 2 <= d <= r + 3.5`` px and the depth is that level minus the darkest pixel within
    ``r + 0.25`` px. The centre is the centroid of the darkness ``max(level - I - 0.4 *
    depth, 0)`` over the pixels within ``r + 0.25`` px of the current centre, recomputed
    ``iterations`` times from the start. Returns (centres (n, 2), score (n,) = depth / level
    in [0, 1]); a void without ring or darkness keeps its start and scores 0.
    """
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) == 0:
        return xy.copy(), np.zeros(0)
    radius = 0.5 * np.asarray(size_px, np.float64).reshape(-1, 1)
    lumen = None if mask is None else np.asarray(mask, bool)
    centre, score, _ = _refine(np.asarray(image), xy, radius, lumen, iterations)
    return centre, score


def _level_range(min_threshold: float, max_threshold: float, step: float, lo: float, hi: float):
    """The detector's thresholds ``min_threshold``, ``+ step``, ... below ``max_threshold``
    (accumulated one step at a time, as OpenCV does) cut to those that split an image whose
    values lie in ``lo .. hi`` (a threshold below ``lo`` makes it all white, one at or above
    ``hi`` all black: no blob either way). Returns the (min, max) thresholds to give the
    detector, or None if no threshold is left."""
    ladder = _ladder(float(min_threshold), float(max_threshold), float(step))
    first, end = np.searchsorted(ladder, (lo, hi))
    if first >= end:
        return None
    return float(ladder[first]), min(float(ladder[end - 1]) + 0.5 * float(step), float(max_threshold))


@functools.lru_cache(maxsize=16)
def _ladder(min_threshold: float, max_threshold: float, step: float) -> np.ndarray:
    """The detector's thresholds ``min_threshold``, ``+ step``, ... below ``max_threshold``,
    accumulated one step at a time (ascending; cached, read-only)."""
    count = max(int(np.ceil((max_threshold - min_threshold) / step)), 0) + 1
    ladder = np.add.accumulate(np.r_[min_threshold, np.full(count, step)])
    ladder = ladder[ladder < max_threshold]
    ladder.flags.writeable = False
    return ladder


_TINY = 1e-12
"""OpenCV refuses a blob filter's minimum of 0: this stands for it (no contour with an area
has a ratio that small)."""


def _upper_limit(value: float) -> float:
    """OpenCV's blob filters keep ``min <= v < max`` (single precision): an inclusive maximum
    for it (1, the top of every ratio, means no limit)."""
    if value >= 1.0:
        return 1e9
    return float(np.nextafter(np.float32(max(value, _TINY)), np.float32(np.inf)))


@functools.lru_cache(maxsize=32)
def _detector_params(levels: tuple[float, float], step: float, repeatability: int, area, circularity, convexity,
                     inertia) -> cv2.SimpleBlobDetector_Params:
    """``cv2.SimpleBlobDetector_Params`` for dark blobs: thresholds ``levels`` (min, max) every
    ``step``, at least ``repeatability`` levels, and the (min, max) of each filter as OpenCV takes
    them (see :func:`detect_blobs`). Cached: not to be changed."""
    params = cv2.SimpleBlobDetector_Params()
    params.minThreshold, params.maxThreshold = levels
    params.thresholdStep = step
    params.minRepeatability = repeatability
    params.minDistBetweenBlobs = 1.0
    params.filterByColor = True
    params.blobColor = 0
    params.filterByArea = True
    params.minArea, params.maxArea = area
    params.filterByCircularity = True
    params.minCircularity, params.maxCircularity = circularity
    params.filterByConvexity = True
    params.minConvexity, params.maxConvexity = convexity
    params.filterByInertia = True
    params.minInertiaRatio, params.maxInertiaRatio = inertia
    return params


def detect_blobs(
    image: np.ndarray,
    *,
    min_threshold: float,
    max_threshold: float,
    threshold_step: float,
    min_area: float,
    max_area: float,
    min_circularity: float,
    min_convexity: float,
    min_inertia: float,
    max_circularity: float = 1.0,
    max_convexity: float = 1.0,
    max_inertia: float = 1.0,
    roi=None,
    mask=None,
    min_repeatability: int = 2,
) -> Candidates:
    """Dark blobs found by ``cv2.SimpleBlobDetector`` (blobColor 0), refined to sub-pixel.

    ``image`` (rows, cols) uint8 (other types are clipped to 0..255); thresholds in grey
    levels (the detector binarises at ``min_threshold``, ``+ threshold_step``, ... below
    ``max_threshold`` and keeps blobs seen at ``min_repeatability`` levels, capped at the
    number of levels); areas in px²; circularity, convexity and inertia ratio each within
    ``min_* .. max_*`` (inclusive, in [0, 1]; a maximum of 1 is no limit). ``roi``
    ``(x0, y0, x1, y1)`` (end excluded) limits where blob centres may lie; ``mask`` (rows,
    cols) bool, when given, drops blobs outside it (a blob whose centre pixel is outside still
    counts as inside when more than half of its ring pixels, see
    :func:`refine_dark_centroid`, are in the mask: a void that is a hole in it).

    The detector sees the ROI grown by the largest blob's radius; thresholds that cannot split
    what it sees are left out (they find nothing).

    Each keypoint is refined with :func:`refine_dark_centroid` (given ``mask``); the score is
    the void's depth relative to its surroundings in [0, 1], the size the keypoint's diameter
    in px.
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {img.shape}")
    if img.dtype != np.uint8:
        img = np.clip(np.nan_to_num(img), 0, 255).astype(np.uint8)
    if not min_threshold < max_threshold or threshold_step <= 0:
        raise ValueError(
            f"blob thresholds need min_threshold < max_threshold and threshold_step > 0, got "
            f"{min_threshold}, {max_threshold}, {threshold_step}"
        )
    for name, lo, hi in (("area", min_area, max_area), ("circularity", min_circularity, max_circularity),
                         ("convexity", min_convexity, max_convexity), ("inertia", min_inertia, max_inertia)):
        if not 0 <= lo <= hi:
            raise ValueError(f"blob {name} needs 0 <= minimum <= maximum, got {lo} and {hi}")
    x0, y0, x1, y1 = _clip_roi(roi, img.shape)
    if x1 <= x0 or y1 <= y0:
        return Candidates.empty()
    pad = int(np.ceil(np.sqrt(max(max_area, 1.0) / np.pi))) + 4
    cx0, cy0 = max(x0 - pad, 0), max(y0 - pad, 0)
    cx1, cy1 = min(x1 + pad, img.shape[1]), min(y1 + pad, img.shape[0])
    crop = img[cy0:cy1, cx0:cx1]
    lo, hi, _, _ = cv2.minMaxLoc(crop)
    levels = _level_range(min_threshold, max_threshold, threshold_step, lo, hi)
    if levels is None:
        return Candidates.empty()
    n_levels = int(np.ceil((max_threshold - min_threshold) / threshold_step))
    params = _detector_params(
        levels, float(threshold_step), int(max(1, min(min_repeatability, n_levels))),
        (max(float(min_area), _TINY), max(float(max_area), _TINY)),
        (max(float(min_circularity), _TINY), _upper_limit(max_circularity)),
        (max(float(min_convexity), _TINY), _upper_limit(max_convexity)),
        (max(float(min_inertia), _TINY), _upper_limit(max_inertia)))
    keypoints = cv2.SimpleBlobDetector_create(params).detect(crop)
    if not keypoints:
        return Candidates.empty()
    kp = np.array([(k.pt[0] + cx0, k.pt[1] + cy0, k.size) for k in keypoints], np.float64)
    size = np.maximum(kp[:, 2], 1.0)
    m = checked_mask(mask, img.shape)
    xy, score, lumen_ring = _refine(img, kp[:, :2], 0.5 * size[:, None], m, 2)
    keep = (xy[:, 0] >= x0 - 0.5) & (xy[:, 0] < x1 - 0.5) & (xy[:, 1] >= y0 - 0.5) & (xy[:, 1] < y1 - 0.5)
    if m is not None:
        ix = np.minimum(np.maximum(np.floor(xy[:, 0] + 0.5).astype(np.intp), 0), m.shape[1] - 1)
        iy = np.minimum(np.maximum(np.floor(xy[:, 1] + 0.5).astype(np.intp), 0), m.shape[0] - 1)
        keep &= m[iy, ix] | (lumen_ring > 0.5)
    n = int(keep.sum())
    return Candidates(
        xy=xy[keep], score=score[keep], source=np.full(n, BLOB_SOURCE, int), size_px=size[keep]
    )


def cut_template(image: np.ndarray, center_xy, size_px: int) -> np.ndarray:
    """A ``size_px`` x ``size_px`` patch of ``image`` centred exactly on ``center_xy`` (px).

    ``size_px`` must be odd and >= 3. Sub-pixel centres are resampled bilinearly
    (``cv2.getRectSubPix``), so the patch's centre pixel is the given point. Raises
    ValueError if the patch would reach outside the image. A uint8 image gives a uint8
    template, any other a float32 one.
    """
    img = np.asarray(image)
    size = int(size_px)
    if size != size_px or size < 3 or size % 2 == 0:
        raise ValueError(f"template size must be an odd whole number >= 3 px, got {size_px}")
    cx, cy = (float(v) for v in center_xy)
    half = size // 2
    h, w = img.shape[:2]
    if cx - half < 0 or cy - half < 0 or cx + half > w - 1 or cy + half > h - 1:
        raise ValueError(
            f"template of {size} px at ({cx:.2f}, {cy:.2f}) reaches outside the {w} x {h} image"
        )
    src = img if img.dtype in (np.uint8, np.float32) else img.astype(np.float32)
    return cv2.getRectSubPix(src, (size, size), (cx, cy))


def save_template(path: str | os.PathLike, template: np.ndarray, *, force: bool = False) -> Path:
    """Write ``template`` as an 8-bit grey PNG (atomically; refuses an existing file unless
    ``force``) and return its path. Float templates are rounded and clipped to 0..255."""
    t = np.asarray(template)
    if t.ndim != 2 or t.shape[0] % 2 == 0 or t.shape[1] % 2 == 0:
        raise ValueError(f"template sides must be odd, got shape {t.shape}")
    if t.dtype != np.uint8:
        t = np.clip(np.rint(t), 0, 255).astype(np.uint8)
    refuse_existing(path, force)
    ok, buf = cv2.imencode(".png", t)
    if not ok:
        raise UtmrError(f"{path}: could not encode the template as PNG")
    return atomic_write_bytes(path, buf.tobytes())


def load_template(path: str | os.PathLike) -> np.ndarray:
    """Read a template PNG as a 2-D uint8 array (colour PNGs are converted to grey).

    Raises :class:`UtmrError` naming the file if it is missing, not an image, or has an even
    side.
    """
    try:
        data = np.fromfile(os.fspath(path), np.uint8)
    except OSError as exc:
        raise UtmrError(f"{path}: cannot read template ({exc.strerror or exc})") from exc
    t = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if t is None:
        raise UtmrError(f"{path}: not a readable PNG image")
    if t.shape[0] % 2 == 0 or t.shape[1] % 2 == 0:
        raise UtmrError(f"{path}: template sides must be odd, got {t.shape[1]} x {t.shape[0]} px")
    return t
