"""Stage 4: an ordered list of morphological operations (``cv2.morphologyEx``).

Each :class:`~utmr.pipeline.schema.MorphOp` names the operation (dilate, erode, open, close,
gradient, tophat, blackhat), the structuring element's size in px (``size`` x ``size``) and
its shape (rect, cross, ellipse). Borders are handled as by OpenCV's defaults (erosion treats
outside pixels as maximal, dilation as minimal), so no border artefacts appear.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import cv2
import numpy as np

from utmr.pipeline.schema import MORPH_OPERATIONS, MORPH_SHAPES, MorphOp

_OPS = {
    "dilate": cv2.MORPH_DILATE,
    "erode": cv2.MORPH_ERODE,
    "open": cv2.MORPH_OPEN,
    "close": cv2.MORPH_CLOSE,
    "gradient": cv2.MORPH_GRADIENT,
    "tophat": cv2.MORPH_TOPHAT,
    "blackhat": cv2.MORPH_BLACKHAT,
}
_SHAPES = {"rect": cv2.MORPH_RECT, "cross": cv2.MORPH_CROSS, "ellipse": cv2.MORPH_ELLIPSE}


@functools.lru_cache(maxsize=64)
def structuring_element(shape: str, size: int) -> np.ndarray:
    """The ``size`` x ``size`` uint8 structuring element of ``shape`` (read-only, cached)."""
    if shape not in _SHAPES:
        raise ValueError(f"shape {shape!r} is not one of {', '.join(MORPH_SHAPES)}")
    if size < 1:
        raise ValueError(f"kernel size must be at least 1 px, got {size}")
    kernel = cv2.getStructuringElement(_SHAPES[shape], (int(size), int(size)))
    kernel.setflags(write=False)
    return kernel


def apply_morphology(image: np.ndarray, ops: Iterable[MorphOp]) -> np.ndarray:
    """Apply ``ops`` in order to a 2-D uint8 image and return the result (a new array; the
    input itself when ``ops`` is empty)."""
    out = image
    for op in ops:
        if op.op not in _OPS:
            raise ValueError(f"operation {op.op!r} is not one of {', '.join(MORPH_OPERATIONS)}")
        out = cv2.morphologyEx(out, _OPS[op.op], structuring_element(op.shape, op.size))
    return out
