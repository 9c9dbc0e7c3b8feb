"""Known-answer tests of mask.grow_px (utmr.pipeline.vessel_mask.flood_fill_mask)."""

import numpy as np

from utmr.pipeline.params import Params
from utmr.pipeline.vessel_mask import flood_fill_mask


def _square_contour():
    img = np.zeros((40, 40), np.uint8)
    img[10, 10:31] = img[30, 10:31] = img[10:31, 10] = img[10:31, 30] = 255
    return img


def test_grow_dilates_the_fill_by_a_disc():
    plain = flood_fill_mask(_square_contour(), (20, 20))
    assert plain.sum() == 19 * 19 and plain[11:30, 11:30].all()
    grown = flood_fill_mask(_square_contour(), (20, 20), grow_px=2)
    assert grown[9:32, 11:30].all() and grown[11:30, 9:32].all()  # 2 px out along the sides
    assert not grown[8, 20] and not grown[20, 32]  # not 3 px
    assert grown[10, 10] and not grown[9, 9]  # the corner is rounded (distance 2.8 px)
    assert (grown >= plain).all()


def test_grow_is_optional_in_presets_and_off_by_default():
    defaults = Params.defaults()
    assert defaults.get("mask.grow_px") == 0
    doc = defaults.to_document()
    assert "grow_px" not in doc["stages"]["mask"]
    grown = defaults.replace({"mask.grow_px": 3})
    doc = grown.to_document()
    assert doc["stages"]["mask"]["grow_px"] == 3 and Params.from_document(doc) == grown
