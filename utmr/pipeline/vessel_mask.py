"""Stage 5: the vessel mask, by flood fill of the closed contour around a seed in the lumen.

The fill starts at a seed ``(x, y)`` px (x = column, y = row, rounded to the nearest pixel). On
an edge map (nonzero = contour) it fills the zero pixels connected to the seed; on a gray image
(``edge_map=False``) it fills the pixels within ``tolerance`` gray levels of the seed's level.
Holes inside the filled region (markers and their edges in the lumen) are then filled too.

A fill that cannot be a vessel is reported with :class:`MaskError` (a ``ValueError`` whose
message says why), never returned as a mask: a seed outside the frame or on the contour, a fill
reaching all four frame borders (the seed is outside every closed contour, or the contour is
open), a fill smaller than ``min_area_px`` or covering more than ``max_area_fraction`` of the
frame.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


class MaskError(ValueError):
    """The flood fill did not give a vessel mask; the message says why."""


def seed_pixel(seed_xy, shape) -> tuple[int, int]:
    """The pixel ``(col, row)`` holding the seed ``seed_xy`` ([x, y] px, pixel centres at whole
    numbers) in a frame of ``shape`` (rows, cols); :class:`MaskError` if it lies outside."""
    x, y = float(seed_xy[0]), float(seed_xy[1])
    rows, cols = shape
    if not (-0.5 <= x < cols - 0.5 and -0.5 <= y < rows - 0.5):
        raise MaskError(f"seed ({x:g}, {y:g}) is outside the {cols} x {rows} frame")
    return int(np.floor(x + 0.5)), int(np.floor(y + 0.5))


def _filled(box: np.ndarray) -> np.ndarray:
    """A 0/1 uint8 ``box`` with its holes filled (everything not 4-connected to the outside of
    the box through zeros), as bool."""
    padded = cv2.copyMakeBorder(box, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    cv2.floodFill(padded, None, (0, 0), 2, 0, 0, 4 | cv2.FLOODFILL_FIXED_RANGE)
    return padded[1:-1, 1:-1] != 2


def fill_holes(region: np.ndarray) -> np.ndarray:
    """``region`` (2-D, nonzero = inside) with every hole filled: the pixels not connected to
    the frame's outside through the complement (4-connected). Returns a bool array."""
    region = np.asarray(region)
    inside = region.view(np.uint8) if region.dtype == bool else (region != 0).view(np.uint8)
    out = np.zeros(region.shape, dtype=bool)
    x, y, w, h = cv2.boundingRect(inside)
    if w == 0 or h == 0:
        return out
    out[y:y + h, x:x + w] = _filled(inside[y:y + h, x:x + w])
    return out


def _grown_box(rect, margin: int, shape) -> tuple[int, int, int, int]:
    """``rect`` (x, y, w, h) grown by ``margin`` px on every side and clipped to ``shape``, as
    (x0, y0, x1, y1), ends excluded."""
    x, y, w, h = rect
    rows, cols = shape
    return max(0, x - margin), max(0, y - margin), min(cols, x + w + margin), min(rows, y + h + margin)


def _closed_small(box: np.ndarray, size: int, max_area_px: int) -> np.ndarray:
    """``box`` (0/1 uint8) closed with a ``size`` px ellipse, keeping of what the closing adds
    only the 8-connected parts of at most ``max_area_px`` px (all of it if ``max_area_px`` < 1)."""
    closed = _closed(box, size)
    if max_area_px < 1:
        return closed
    added = np.greater(closed, box).view(np.uint8)
    n, labels = cv2.connectedComponents(added, connectivity=8, ltype=_label_type(added.shape))
    large = np.flatnonzero(np.bincount(labels.ravel(), minlength=n)[1:] > max_area_px) + 1
    if len(large) <= _FEW_PARTS:  # the usual case: zero the few large parts one by one
        for part in large.tolist():
            closed[labels == part] = 0
        return np.bitwise_or(closed, box, out=closed)
    keep = np.ones(n, np.uint8)  # many: one look-up over the box
    keep[0] = 0
    keep[large] = 0
    return box | keep[labels]


_FEW_PARTS = 4  # up to this many large added parts are zeroed one by one, more through a table


def _label_type(shape) -> int:
    """The label type for 8-connected parts of an image of ``shape``: ``cv2.CV_16U`` when every
    label fits (a 2 x 2 block holds pixels of one part at most), else ``cv2.CV_32S``."""
    rows, cols = shape  # OpenCV wants the count of labels, background included, below 0xFFFF
    return cv2.CV_16U if -(-rows // 2) * -(-cols // 2) < 0xFFFF else cv2.CV_32S


def _closed(box: np.ndarray, size: int) -> np.ndarray:
    """Closing of a 0/1 uint8 ``box`` with the ``size`` px ellipse, with OpenCV's default border
    (outside pixels never add to the dilation nor remove from the erosion): exactly
    ``cv2.morphologyEx(box, MORPH_CLOSE, ellipse)``, through :func:`_ellipse_pass` where the
    ellipse's rows are centred on its anchor (odd sizes)."""
    rows = _ellipse_rows(int(size))
    if rows is None:
        return cv2.morphologyEx(box, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    return _ellipse_pass(_ellipse_pass(box, rows, dilate=True), rows, dilate=False)


@functools.lru_cache(maxsize=32)
def _ellipse_rows(size: int) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    """The rows of OpenCV's ``size`` px ellipse kernel as (row offsets from the anchor, px;
    half-widths, px), or None if a row is not centred on the anchor's column."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    anchor = size // 2
    offsets, halves = [], []
    for i, row in enumerate(kernel):
        cols = np.flatnonzero(row)
        if len(cols) == 0:
            continue
        half = anchor - int(cols[0])
        if half < 0 or int(cols[-1]) != anchor + half or len(cols) != 2 * half + 1:
            return None
        offsets.append(i - anchor)
        halves.append(half)
    return tuple(offsets), tuple(halves)


@functools.lru_cache(maxsize=32)
def _running_plan(halves: tuple[int, ...]) -> tuple[tuple[int, int], ...]:
    """How :func:`_ellipse_pass` builds the running windows of the half-widths ``halves`` (px)
    it needs: (half-width, shift) steps, each window the combination of an earlier one (the
    previous step's; the box itself before the first) shifted by -shift and +shift. A window of
    half-width ``a`` so gives one of ``a + shift`` for shifts up to ``a`` (up to 1 from the box,
    whose window is a single pixel: that step also takes the centre); missing half-widths are
    reached by doubling."""
    steps, have = [], 0
    for half in sorted(set(halves) - {0}):
        while have < half:
            reach = min(half, 2 * have) if have else 1
            steps.append((reach, reach - have))
            have = reach
    return tuple(steps)


def _ellipse_pass(box: np.ndarray, rows, *, dilate: bool) -> np.ndarray:
    """Dilation (or erosion) of a 0/1 uint8 ``box`` by a kernel given as ``rows`` (row offsets,
    half-widths; see :func:`_ellipse_rows`): the maximum (minimum) over the kernel's rows of the
    box's running maximum (minimum) over the row's width, shifted by the row's offset. On 0/1
    pixels maximum and minimum are bitwise or and and, so whole rows are combined 8 pixels at
    a time. The box is padded with 0 for a dilation and 1 for an erosion (OpenCV's border).
    Returns a view into a larger array."""
    offsets, halves = rows
    h, w = box.shape
    side, top, bottom = max(halves), -min(offsets), max(offsets)
    width = -(-(w + 2 * side) // 8) * 8
    fill = 0 if dilate else 1
    op = np.bitwise_or if dilate else np.bitwise_and
    padded = np.full((h + top + bottom, width), fill, np.uint8)
    padded[top:top + h, side:side + w] = box
    # running[k]: flat rows, each pixel combined with the k pixels either side (exact in the
    # box's columns: the padding is at least ``side`` wide, so no window crosses a row end;
    # the first and last ``shift`` pixels, which no window reaches, are set to the padding)
    flat = padded.ravel()
    plan = _running_plan(halves)
    stack = np.empty((len(plan), flat.size), np.uint8)
    running = {0: flat}
    previous = flat
    for wider, (half, shift) in zip(stack, plan):
        op(previous[:-2 * shift], previous[2 * shift:], out=wider[shift:-shift])
        if previous is flat:
            op(wider[1:-1], flat[1:-1], out=wider[1:-1])
        wider[:shift] = fill
        wider[-shift:] = fill
        running[half] = previous = wider
    words = width // 8
    chunks = [running[half].view(np.uint64)[(top + dy) * words:(top + dy + h) * words]
              for dy, half in zip(offsets, halves)]
    out = chunks[0].copy() if len(chunks) == 1 else op(chunks[0], chunks[1])
    for chunk in chunks[2:]:
        op(out, chunk, out=out)
    return out.view(np.uint8).reshape(h, width)[:, side:side + w]


def flood_fill_mask(image: np.ndarray, seed_xy, *, edge_map: bool = True, tolerance: int = 0,
                    connectivity: int = 4, close_px: int = 0, holes: bool = True, min_area_px: int = 1,
                    max_area_fraction: float = 1.0, grow_px: int = 0, close_max_area_px: int = 0,
                    frame_area_px: int | None = None) -> np.ndarray:
    """The vessel mask (2-D bool) grown from ``seed_xy`` in a uint8 ``image``.

    ``edge_map``: ``image`` is a contour map (nonzero = contour) and the zero pixels connected
    to the seed are filled; else the pixels within ``tolerance`` gray levels of the seed's.
    ``connectivity`` is 4 or 8. ``close_px`` > 0 closes the filled region with an elliptic
    kernel of that size (px), which takes in notches where a marker void touches the wall;
    ``close_max_area_px`` > 0 keeps only the parts the closing adds of at most that area (px²,
    8-connected parts), so a notch is taken in but not a wide concavity of the lumen such as the
    bifurcation's apex; ``holes`` then fills holes in the result; ``grow_px`` > 0 then dilates it with a disc of
    radius ``grow_px`` px (takes in the dark rim along the wall and the voids touching it; the
    area checks see the grown mask; ``frame_area_px``, the frame's area when ``image`` is a window
    cut from it, is what ``max_area_fraction`` is a fraction of, default the image's). Raises
    :class:`MaskError` (see the module docstring). The closing and the hole filling work on the
    fill's bounding box (grown by the kernel size): nothing outside it can change.
    """
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"flood_fill_mask needs a 2-D uint8 image, got {image.dtype} {image.shape}")
    if connectivity not in (4, 8):
        raise ValueError(f"connectivity must be 4 or 8, got {connectivity}")
    col, row = seed_pixel(seed_xy, image.shape)
    if edge_map and image[row, col] != 0:
        raise MaskError(f"seed ({seed_xy[0]:g}, {seed_xy[1]:g}) lies on the contour, not inside it")
    rows, cols = image.shape
    ff = np.zeros((rows + 2, cols + 2), dtype=np.uint8)
    diff = 0 if edge_map else int(tolerance)
    flags = connectivity | cv2.FLOODFILL_MASK_ONLY | cv2.FLOODFILL_FIXED_RANGE | (1 << 8)
    rect = cv2.floodFill(image, ff, (col, row), 0, diff, diff, flags)[3]
    if rect == (0, 0, cols, rows):
        raise MaskError(
            f"the fill from seed ({seed_xy[0]:g}, {seed_xy[1]:g}) reaches all four frame borders: "
            "the seed is outside every closed contour, or the contour is open"
        )
    closing = int(close_px) if close_px > 1 else 0
    grow = max(int(grow_px), 0)
    x0, y0, x1, y1 = _grown_box(rect, closing + grow, (rows, cols))
    box = ff[1 + y0:1 + y1, 1 + x0:1 + x1]
    if closing:
        box = _closed_small(box, closing, int(close_max_area_px))
    box = _filled(box) if holes else box.view(bool)
    if grow:
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))
        box = cv2.dilate(box.view(np.uint8), disc).view(bool)
    area = int(np.count_nonzero(box))
    if area < min_area_px:
        raise MaskError(f"the fill from seed ({seed_xy[0]:g}, {seed_xy[1]:g}) has only {area} px "
                        f"(minimum {min_area_px} px)")
    fraction = area / float(rows * cols if frame_area_px is None else frame_area_px)
    if fraction > max_area_fraction:
        raise MaskError(
            f"the fill from seed ({seed_xy[0]:g}, {seed_xy[1]:g}) floods {100 * fraction:.0f} % of "
            f"the frame (limit {100 * max_area_fraction:.0f} %): the contour is not closed"
        )
    mask = np.zeros((rows, cols), dtype=bool)
    mask[y0:y1, x0:x1] = box
    return mask


def auto_seed(image: np.ndarray, contour: np.ndarray | None = None, *, threshold: int = 0) -> tuple[float, float]:
    """An automatic seed ``(x, y)`` px: the centre of the widest bright region, i.e. the pixel
    farthest from any dark pixel and any contour pixel (city-block distance; the first such
    pixel in row order on ties).

    Bright means above ``threshold`` gray levels in the uint8 ``image`` (0 = Otsu's threshold);
    ``contour`` (optional, same shape, nonzero = contour) removes contour pixels from the bright
    region so the seed never lies on one. Raises :class:`MaskError` if nothing is bright.
    """
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"auto_seed needs a 2-D uint8 image, got {image.dtype} {image.shape}")
    if threshold <= 0:
        _, bright = cv2.threshold(image, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    else:
        _, bright = cv2.threshold(image, int(threshold), 255, cv2.THRESH_BINARY)
    if contour is not None:
        bright = cv2.bitwise_and(bright, cv2.compare(contour, 0, cv2.CMP_EQ))
    distance = cv2.distanceTransform(bright, cv2.DIST_L1, 3)
    _, peak, _, (col, row) = cv2.minMaxLoc(distance)
    if peak <= 0:
        raise MaskError("no bright pixel off the contour for an automatic seed "
                        f"(threshold {'Otsu' if threshold <= 0 else threshold})")
    return float(col), float(row)


def grow_into_bright(mask: np.ndarray, image: np.ndarray, *, steps: int, level: float) -> np.ndarray:
    """``mask`` (2-D bool) grown by up to ``steps`` px (4-connected steps) into the pixels of
    ``image`` (same shape, any numeric type) at least ``level`` (0..1) times the median gray
    level inside the mask:
    the partial-volume rim along the wall, which a fill stopped by the edge pixels leaves out,
    without the dark wall beyond. Returns a new bool array (``mask`` itself if ``steps`` < 1).
    Each step is the 4-neighbour dilation kept to the bright pixels and the mask (which the
    growth always holds); a uint8 image is thresholded at the least whole gray level that
    reaches ``level`` times the median (the same pixels)."""
    if not 0.0 <= level <= 1.0:
        raise ValueError(f"grow level must lie in 0..1, got {level}")
    m = np.asarray(mask, bool)
    img = np.asarray(image)
    if img.shape != m.shape:
        raise ValueError(f"image shape {img.shape} differs from mask shape {m.shape}")
    if steps < 1:
        return m
    x, y, w, h = cv2.boundingRect(m.view(np.uint8))
    if w == 0:
        return m
    x0, y0, x1, y1 = _grown_box((x, y, w, h), int(steps), m.shape)
    box = m[y0:y1, x0:x1].view(np.uint8)
    if img.dtype == np.uint8:
        least = level * _median(img[y:y + h, x:x + w], m[y:y + h, x:x + w].view(np.uint8))
        bright = cv2.threshold(img[y0:y1, x0:x1], float(np.ceil(least)) - 1.0, 1, cv2.THRESH_BINARY)[1]
    else:
        bright = (img[y0:y1, x0:x1] >= level * float(np.median(img[m]))).view(np.uint8)
    allowed = cv2.bitwise_or(bright, box)
    grown = box
    for _ in range(int(steps)):
        grown = cv2.bitwise_and(cv2.dilate(grown, _CROSS), allowed)
    out = m.copy()
    out[y0:y1, x0:x1] = grown.view(bool)
    return out


OUTSIDE_FILLS = ("zero", "mean", "edge")


def _median(image: np.ndarray, where: np.ndarray) -> int:
    """The median gray level of a uint8 ``image`` where the uint8 ``where`` is nonzero (the mean
    of the two middle values, rounded down, for an even count; 0 if nowhere), from its
    histogram (``cv2.calcHist``, counted up in float64: exact)."""
    cumulative = np.add.accumulate(cv2.calcHist([image], [0], where, [256], [0, 256]).ravel(), dtype=np.float64)
    n = int(cumulative[-1])
    if n == 0:
        return 0
    low = int(cumulative.searchsorted((n - 1) // 2, side="right"))
    high = low if n % 2 else int(cumulative.searchsorted(n // 2, side="right"))
    return (low + high) // 2


def apply_mask(image: np.ndarray, mask: np.ndarray, *, outside: str = "zero") -> np.ndarray:
    """``image`` inside ``mask``; outside it 0 (``outside="zero"``), the mean gray level inside
    the mask (``"mean"``) or the median gray level of the mask's edge pixels, those with a
    4-neighbour outside it (``"edge"``: the darker rim along the wall then does not stand out
    as a dark crescent, while a void touching the wall still does). Returns a new uint8 array."""
    m = mask.view(np.uint8) if mask.dtype == bool else (mask != 0).view(np.uint8)
    if outside == "zero":
        fill = 0
    elif outside == "mean":
        fill = int(round(cv2.mean(image, m)[0]))
    elif outside == "edge":
        x, y, w, h = cv2.boundingRect(m)
        fill = 0
        if w:
            box = m[y:y + h, x:x + w]
            rim = cv2.compare(box, cv2.erode(box, _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0), cv2.CMP_GT)
            fill = _median(image[y:y + h, x:x + w], rim)
    else:
        raise ValueError(f"outside must be one of {', '.join(OUTSIDE_FILLS)}, got {outside!r}")
    out = np.full_like(image, fill)
    cv2.copyTo(image, m, out)
    return out
