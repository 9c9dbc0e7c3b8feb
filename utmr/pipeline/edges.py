"""Stage 3: Canny edges of a uint8 image.

Thresholds are given in units of the 3 x 3 Sobel gradient (the scale ``cv2.Canny`` uses with
aperture 3: a ramp of 1 gray level per px has gradient 8) and scaled for larger apertures (by
16 for 5 x 5 and 256 for 7 x 7, the factors by which their Sobel kernels amplify a linear
ramp), so the same thresholds find about the same smooth edges with aperture 3, 5 or 7.
"""

from __future__ import annotations

import cv2
import numpy as np

APERTURE_SCALE = {3: 1.0, 5: 16.0, 7: 256.0}


def canny_edges(image: np.ndarray, *, low_threshold: float, high_threshold: float,
                aperture: int = 3, l2_gradient: bool = False) -> np.ndarray:
    """Canny edge map (uint8, 255 on edges, 0 elsewhere) of a 2-D uint8 ``image``.

    ``low_threshold`` / ``high_threshold`` are the hysteresis thresholds in 3 x 3 Sobel units
    (see the module docstring); ``aperture`` is the Sobel size (3, 5 or 7); ``l2_gradient``
    uses ``sqrt(dx^2 + dy^2)`` instead of ``|dx| + |dy|``.
    """
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(f"canny_edges needs a 2-D uint8 image, got {image.dtype} {image.shape}")
    if aperture not in APERTURE_SCALE:
        raise ValueError(f"aperture must be 3, 5 or 7, got {aperture}")
    scale = APERTURE_SCALE[aperture]
    return cv2.Canny(image, float(low_threshold) * scale, float(high_threshold) * scale,
                     apertureSize=int(aperture), L2gradient=bool(l2_gradient))
