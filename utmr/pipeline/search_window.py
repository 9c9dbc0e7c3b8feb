"""The search window: stages 2-5 (filter, edges, morphology, fill) around the latest frames' vessel.

Frames come a few per second and the vessel moves little between them, while the filter, Canny
and the morphology cost as much on the tissue around it as on the lumen. With a previous
frame's fill known, the chain runs these stages only in a window: that fill's bounding box
grown by a margin, grown further to lengths the DFT handles fast, or to the whole axis where it
would reach the frame's border (so the FFT's wrap-around there is the whole frame's, as in
:func:`~utmr.pipeline.fft_filter.lowpass_in_box`).

Inside the window the stages give nearly what they give on the whole frame. Near its edge
they differ: the filter mixes in the window's opposite edge within ``4 * sigma + 1`` px of it,
Canny's gradient and thinning look ``aperture // 2 + 1`` px beyond a pixel, and each
morphological operation its kernel's reach (twice its half-size for the compound ones). A fill
whose bounding box comes within that reach (:func:`front_reach_px`, plus what the mask stage's
own closing and growth reach) of a window side inside the frame is not trusted (:func:`holds`):
the chain then runs the stages again on the whole frame. The window's core is the union of the
latest frames' fills (:data:`~utmr.pipeline.tracking.VESSEL_BOXES` of them), so a fill that
changes its shape from frame to frame (a branch filled in one frame and not in the next) stays
inside it.

It is an approximation, not an identity, in two ways no reach removes: the filter's DFT of the
window's length rounds differently from the whole frame's (about 1 % of the pixels 1 gray
level apart anywhere in the window), which can move an edge pixel; and Canny keeps a weak edge
connected through weak edges to a strong one however far away, so a strong edge outside the
window can decide an edge inside it. On the shipped real series with ``kcl.json`` the masks and
markers are the same as on the whole frame in all 100 frames; on random moving tubes a few
frames in a hundred differ by a few pixels of mask.

Boxes are ``(x0, y0, x1, y1)`` in px, ends excluded, x = column, y = row.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from utmr.pipeline.fft_filter import efficient_span
from utmr.pipeline.schema import MorphOp

_SINGLE_REACH_OPS = ("dilate", "erode", "gradient")
"""Operations whose output at a pixel reads its kernel once (the others, twice in a row)."""


def union(boxes) -> tuple[int, int, int, int]:
    """The bounding box of ``boxes`` (at least one)."""
    x0, y0, x1, y1 = zip(*boxes)
    return min(x0), min(y0), max(x1), max(y1)


def window_box(box: tuple[int, int, int, int], margin_px: int,
               shape: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """``box`` grown by ``margin_px`` on every side, then each axis to an efficient DFT length
    (:func:`~utmr.pipeline.fft_filter.efficient_span`; the whole axis where it reaches a
    border). None if that is the whole frame."""
    rows, cols = shape
    x0, x1 = efficient_span(box[0] - margin_px, box[2] + margin_px, cols)
    y0, y1 = efficient_span(box[1] - margin_px, box[3] + margin_px, rows)
    if (x0, y0, x1, y1) == (0, 0, cols, rows):
        return None
    return x0, y0, x1, y1


def front_reach_px(*, sigma_px: float | None, aperture: int | None, ops: Iterable[MorphOp]) -> int:
    """How far (px) from the window's edge the filter (largest sigma ``sigma_px``, None when
    off), Canny (``aperture``, None when off; its hysteresis is not counted, see the module
    docstring) and the morphology ``ops`` can differ from the whole frame's by more than
    rounding."""
    reach = 0 if sigma_px is None else math.ceil(4.0 * float(sigma_px)) + 1
    if aperture is not None:
        reach += int(aperture) // 2 + 1
    for op in ops:
        reach += (int(op.size) // 2) * (1 if op.op in _SINGLE_REACH_OPS else 2)
    return reach


def holds(box: tuple[int, int, int, int], window: tuple[int, int, int, int], shape: tuple[int, int],
          reach_px: int) -> bool:
    """Whether ``box`` (a fill's bounding box, frame coordinates) lies at least ``reach_px``
    inside both sides of ``window`` along each axis it does not span whole (along such an axis
    the window's wrap-around differs from the frame's at its border sides too)."""
    rows, cols = shape
    x0, y0, x1, y1 = box
    wx0, wy0, wx1, wy1 = window
    across = (wx0 == 0 and wx1 == cols) or (x0 - wx0 >= reach_px and wx1 - x1 >= reach_px)
    down = (wy0 == 0 and wy1 == rows) or (y0 - wy0 >= reach_px and wy1 - y1 >= reach_px)
    return across and down


def contains_point(window: tuple[int, int, int, int], xy) -> bool:
    """Whether the pixel nearest ``xy`` ([x, y] px) lies in ``window``."""
    col, row = math.floor(float(xy[0]) + 0.5), math.floor(float(xy[1]) + 0.5)
    x0, y0, x1, y1 = window
    return x0 <= col < x1 and y0 <= row < y1
