"""Known-answer tests of the difference-of-Gaussians marker detector (utmr.pipeline.dog)."""

import cv2
import numpy as np
import pytest

from utmr.pipeline.dog import DOG_SOURCE, detect_dog
from utmr.pipeline.markers import detect_blobs

KW = dict(sigma_small_px=0.7, sigma_large_px=2.0, min_separation_px=2)


def _disc_image(shape, centres, depths, radius=1.5, background=None, supersample=8):
    """Float image: ``background`` (default 200) minus discs of ``depth`` gray levels at the
    sub-pixel ``centres`` [x, y], drawn by area coverage (supersampled)."""
    rows, cols = shape
    img = np.full(shape, 200.0) if background is None else np.array(background, float)
    offs = (np.arange(supersample) + 0.5) / supersample - 0.5
    yy, xx = np.mgrid[0:rows, 0:cols].astype(float)
    for (cx, cy), depth in zip(centres, depths):
        cover = np.zeros(shape)
        for oy in offs:
            for ox in offs:
                cover += np.hypot(xx + ox - cx, yy + oy - cy) <= radius
        img -= depth * cover / supersample**2
    return img


def _nearest(found_xy, xy):
    d = np.hypot(*(found_xy - np.asarray(xy)).T)
    return d.min() if len(d) else np.inf


def test_finds_dark_discs_at_subpixel_positions():
    centres = [(10.3, 12.6), (25.75, 9.2), (18.5, 27.45), (34.1, 30.9)]
    img = np.clip(np.rint(_disc_image((40, 44), centres, [80] * 4)), 0, 255).astype(np.uint8)
    found = detect_dog(img, threshold=5.0, **KW)
    assert len(found) == 4
    for c in centres:
        assert _nearest(found.xy, c) < 0.15
    assert np.all(found.source == DOG_SOURCE)
    assert np.all((found.score > 0) & (found.score <= 1))


def _isolating_threshold(img, xy, radius=3.0):
    """The least global threshold t whose dark region (img < t) has a connected part holding
    the pixel at ``xy`` and lying within ``radius`` px of it, or None if no t does."""
    cx, cy = (int(round(v)) for v in xy)
    for t in range(1, 256):
        dark = (img < t).astype(np.uint8)
        if not dark[cy, cx]:
            continue
        _, labels = cv2.connectedComponents(dark, connectivity=8)
        ys, xs = np.nonzero(labels == labels[cy, cx])
        if np.hypot(xs - xy[0], ys - xy[1]).max() <= radius:
            return t
    return None


def test_faint_disc_on_ramp_found_where_a_global_threshold_fails():
    rows, cols = 30, 40
    x = np.arange(cols, dtype=float)
    ramp = np.tile(np.clip(60.0 + 15.0 * (x - 10.0), 60.0, 250.0), (rows, 1))
    centre = (16.53, 15.4)
    img = np.clip(np.rint(_disc_image((rows, cols), [centre], [30], background=ramp)), 0, 255).astype(np.uint8)
    # the void is no darker than the ramp 2 px to its left: every global threshold that takes
    # it in joins it to the dark side, so the blob detector finds nothing
    assert _isolating_threshold(img, centre) is None
    blobs = detect_blobs(img, min_threshold=10, max_threshold=250, threshold_step=5, min_area=3, max_area=40,
                         min_circularity=0.5, min_convexity=0.6, min_inertia=0.3)
    assert len(blobs) == 0
    # away from the ramp's foot at x = 10 (a kink the DoG sees as a dark line)
    found = detect_dog(img, threshold=4.0, roi=(13, 0, cols, rows), **KW)
    assert len(found) == 1
    assert _nearest(found.xy, centre) < 0.15


def test_threshold_excludes_weak_voids():
    centres = [(10.0, 10.0), (30.0, 10.0)]
    img = np.clip(np.rint(_disc_image((20, 40), centres, [60, 8])), 0, 255).astype(np.uint8)
    low = detect_dog(img, threshold=1.0, **KW)
    assert len(low) == 2
    high = detect_dog(img, threshold=6.0, **KW)
    assert len(high) == 1
    assert _nearest(high.xy, centres[0]) < 0.15
    weak = np.argmax(np.hypot(*(low.xy - np.array(centres[0])).T))
    assert low.score[weak] < high.score[0]


def test_roi_and_mask_are_respected():
    centres = [(8.0, 8.0), (24.0, 8.0), (8.0, 24.0), (24.0, 24.0)]
    img = np.clip(np.rint(_disc_image((32, 32), centres, [70] * 4)), 0, 255).astype(np.uint8)
    in_roi = detect_dog(img, threshold=5.0, roi=(0, 0, 16, 32), **KW)
    assert sorted(np.round(in_roi.xy).tolist()) == [[8, 8], [8, 24]]
    mask = np.zeros(img.shape, bool)
    mask[16:, :] = True
    in_mask = detect_dog(img, threshold=5.0, mask=mask, **KW)
    assert sorted(np.round(in_mask.xy).tolist()) == [[8, 24], [24, 24]]
    both = detect_dog(img, threshold=5.0, roi=(16, 0, 32, 32), mask=mask, **KW)
    assert np.round(both.xy).tolist() == [[24, 24]]


def test_flat_image_and_bad_arguments():
    assert len(detect_dog(np.full((20, 20), 128, np.uint8), threshold=1.0, **KW)) == 0
    with pytest.raises(ValueError, match="sigma"):
        detect_dog(np.zeros((10, 10)), sigma_small_px=2.0, sigma_large_px=1.0, threshold=1.0, min_separation_px=2)
    with pytest.raises(ValueError, match="mask shape"):
        detect_dog(np.zeros((10, 10)), threshold=1.0, mask=np.ones((5, 5), bool), **KW)


def test_elongated_ridge_dropped_round_spot_kept():
    img = np.full((30, 40), 200.0)
    img[:, 30] -= 40.0 + 10.0 * np.cos(2 * np.pi * np.arange(30) / 20.0)  # a dark line, darkest at y = 20
    img = np.clip(np.rint(_disc_image((30, 40), [(12.2, 15.3)], [60], background=img)), 0, 255).astype(np.uint8)
    loose = detect_dog(img, threshold=5.0, max_elongation=1000.0, roi=(4, 4, 36, 26), **KW)
    assert np.any(np.hypot(loose.xy[:, 0] - 30, loose.xy[:, 1] - 20) < 0.5)
    strict = detect_dog(img, threshold=5.0, max_elongation=3.0, roi=(4, 4, 36, 26), **KW)
    assert len(strict) == 1 and _nearest(strict.xy, (12.2, 15.3)) < 0.15


def test_chain_stage_off_by_default_on_from_a_preset_and_old_presets_load():
    from utmr.pipeline import Chain
    from utmr.pipeline.params import Params

    defaults = Params.defaults()
    assert not defaults.enabled("dog")
    doc = defaults.to_document()
    assert "dog" not in doc["stages"]  # at its defaults the stage is left out, as presets before it
    assert Params.from_document(doc) == defaults
    on = defaults.replace({"dog.enabled": True, "dog.threshold": 5.0, "mask.enabled": False,
                           "blobs.enabled": False, "templates.enabled": False})
    doc = on.to_document()
    assert doc["stages"]["dog"]["enabled"] is True and Params.from_document(doc) == on
    centres = [(10.3, 12.6), (25.75, 9.2), (18.5, 27.45)]
    img = np.clip(np.rint(_disc_image((40, 44), centres, [80] * 3)), 0, 255).astype(np.uint8)
    result = Chain(on).run(img)
    assert "dog" not in result.reasons
    assert np.all(result.blob_candidates.source == DOG_SOURCE) and len(result.blob_candidates) == 3
    assert len(result.markers.xy) == 3
    for c in centres:
        assert _nearest(result.markers.xy, c) < 0.15
    off = Chain(defaults.replace({"mask.enabled": False, "blobs.enabled": False, "templates.enabled": False})).run(img)
    assert off.reasons["dog"] == "switched off" and len(off.blob_candidates) == 0


def test_smaller_curvature_of_a_rotated_paraboloid():
    from utmr.pipeline.dog import smaller_curvature

    yy, xx = np.mgrid[0:41, 0:41].astype(float) - 20.0
    angle = np.deg2rad(30.0)
    u = np.cos(angle) * xx + np.sin(angle) * yy
    v = -np.sin(angle) * xx + np.cos(angle) * yy
    img = (0.05 * u * u + 0.2 * v * v).astype(np.float32)  # curvatures 0.1 and 0.4 per px²
    c = smaller_curvature(img, 1.0)[10:31, 10:31]
    # 3 x 3 Sobel second derivatives are 4 times the finite difference: 0.4 for the smaller one
    assert np.allclose(c, 0.4, atol=1e-3)
    assert np.allclose(smaller_curvature(-img, 1.0)[10:31, 10:31], -1.6, atol=1e-3)


def _noisy(img, sigma=3.0, seed=0):
    rng = np.random.default_rng(seed)
    return np.clip(np.rint(img + rng.normal(0.0, sigma, img.shape)), 0, 255).astype(np.uint8)


def _lumen_beside_dark_wall(rows=40, cols=60, wall_x=30):
    """Bright lumen (200) for x < wall_x, dark wall (40) beyond; the mask is the lumen."""
    img = np.full((rows, cols), 200.0)
    img[:, wall_x:] = 40.0
    mask = np.zeros((rows, cols), bool)
    mask[:, :wall_x] = True
    return img, mask


def test_curvature_test_drops_the_wall_edge_keeps_a_void_touching_it():
    img, mask = _lumen_beside_dark_wall()
    void = (28.3, 20.4)  # centre 1.7 px inside the lumen: the void's disc reaches the wall
    free = (12.6, 10.3)
    img = _noisy(_disc_image(img.shape, [void, free], [90, 90], background=img))
    kw = dict(KW, threshold=0.0, mask=mask, search_margin_px=3, max_elongation=100.0)
    loose = detect_dog(img, **kw)
    assert np.count_nonzero(loose.xy[:, 0] > 29.5) > 5  # the DoG alone answers all along the wall
    strict = detect_dog(img, min_curvature_snr=6.0, **kw)
    assert len(strict) == 2 and _nearest(strict.xy, free) < 0.3
    # the dark wall pulls the parabola's centre onto it; the dark centroid in the lumen does not
    assert _nearest(strict.xy, void) > 1.0
    centred = detect_dog(img, min_curvature_snr=6.0, peak_map="curvature", refine="centroid", **kw)
    assert len(centred) == 2
    assert _nearest(centred.xy, void) < 0.5 and _nearest(centred.xy, free) < 0.3


def test_depth_test_drops_dark_spots_beyond_the_lumen():
    img, mask = _lumen_beside_dark_wall()
    inside, outside = (12.0, 20.0), (33.0, 20.0)
    img = np.array(img)
    img[:, 30:] = 120.0  # a gray wall, with a dark spot in it
    img = _noisy(_disc_image(img.shape, [inside, outside], [80, 80], background=img))
    kw = dict(KW, threshold=0.0, min_snr=8.0)
    both = detect_dog(img, **kw)
    assert _nearest(both.xy, inside) < 0.3 and _nearest(both.xy, outside) < 0.3
    # measured against the lumen's level (200), the spot in the wall (about 40) is 80 % dark
    kept = detect_dog(img, max_depth=0.6, mask=mask, search_margin_px=4, **kw)
    assert _nearest(kept.xy, inside) < 0.3 and _nearest(kept.xy, outside) > 2


def test_search_margin_reaches_a_void_just_outside_the_mask():
    img = _noisy(_disc_image((30, 40), [(21.5, 15.0)], [90]))
    mask = np.zeros(img.shape, bool)
    mask[:, :20] = True
    assert len(detect_dog(img, threshold=5.0, mask=mask, **KW)) == 0
    found = detect_dog(img, threshold=5.0, mask=mask, search_margin_px=2, **KW)
    assert len(found) == 1 and _nearest(found.xy, (21.5, 15.0)) < 0.3


def test_noise_units_scale_with_the_noise():
    centres = [(10.0, 10.0), (30.0, 10.0)]
    clean = _disc_image((20, 40), centres, [60, 20])
    quiet, loud = _noisy(clean, sigma=2.0, seed=3), _noisy(clean, sigma=4.0, seed=3)
    assert len(detect_dog(quiet, threshold=0.0, min_snr=10.0, **KW)) == 2
    # twice the noise: the weak void's signal-to-noise ratio halves
    strong_only = detect_dog(loud, threshold=0.0, min_snr=10.0, **KW)
    assert len(strong_only) == 1 and _nearest(strong_only.xy, centres[0]) < 0.3
    assert len(detect_dog(loud, threshold=0.0, min_snr=5.0, **KW)) == 2


def test_curvature_peaks_find_discs_at_subpixel_positions():
    centres = [(10.3, 12.6), (25.75, 9.2), (18.5, 27.45), (34.1, 30.9)]
    img = _noisy(_disc_image((40, 44), centres, [80] * 4), sigma=1.0)
    found = detect_dog(img, threshold=5.0, peak_map="curvature", min_curvature_snr=10.0, **KW)
    assert len(found) == 4
    for c in centres:
        assert _nearest(found.xy, c) < 0.2


@pytest.mark.parametrize("bad, match", [
    (dict(peak_map="hessian"), "peak_map"), (dict(curvature_sigma_px=0.0), "curvature_sigma_px"),
    (dict(max_depth=1.5), "max_depth"), (dict(search_margin_px=-1), "search_margin_px"),
    (dict(refine="gauss"), "refine"),
])
def test_bad_new_arguments(bad, match):
    with pytest.raises(ValueError, match=match):
        detect_dog(np.zeros((10, 10)), threshold=1.0, **KW, **bad)


def test_chain_searches_the_input_frame_beyond_the_mask_when_asked():
    from utmr.pipeline import Chain
    from utmr.pipeline.params import Params

    rows, cols = 60, 80
    lumen = np.full((rows, cols), 30.0)
    lumen[:, 20:50] = 200.0  # the lumen's last column is x = 49
    on_wall, free = (46.5, 22.3), (34.6, 40.2)
    img = _noisy(_disc_image((rows, cols), [on_wall, free], [90, 90], background=lumen), sigma=2.0)
    params = Params.defaults().replace({
        "mask.seed": (35.0, 30.0), "blobs.enabled": False, "templates.enabled": False, "dog.enabled": True,
        "dog.image": "input", "dog.threshold": 0.0, "dog.min_curvature_snr": 6.0, "dog.peak_map": "curvature",
        "dog.search_margin_px": 2, "dog.refine": "centroid", "dog.max_elongation": 100.0})
    chain = Chain(params)
    result = chain.run(img)
    assert result.mask is not None and not result.mask[22, 50]
    assert "dog" not in result.reasons
    found = result.blob_candidates.xy
    assert len(found) == 2
    assert _nearest(found, on_wall) < 0.4 and _nearest(found, free) < 0.3
    # the masked image's filled outside makes a false edge all along the mask's border
    masked = Chain(params.replace({"dog.image": "masked"})).run(img).blob_candidates.xy
    assert len(masked) > 10
    # only the DoG stage runs again when one of its parameters changes
    again = chain.run(img, params=params.replace({"dog.min_curvature_snr": 7.0}))
    assert "dog" not in again.cached and {"mask", "blobs", "filter"} <= again.cached


def test_lumen_grown_into_the_bright_rim_reaches_a_void_there_not_the_wall():
    img, _ = _lumen_beside_dark_wall()  # lumen x < 30, wall beyond
    void, free = (27.5, 20.0), (12.0, 12.0)
    img = _noisy(_disc_image(img.shape, [void, free], [80, 80], background=img))
    short = np.zeros(img.shape, bool)
    short[:, :26] = True  # a mask from edges stops 4 px short of the wall
    kw = dict(KW, threshold=0.0, min_curvature_snr=6.0, mask=short, max_elongation=100.0)
    assert _nearest(detect_dog(img, **kw).xy, void) > 2
    grown = detect_dog(img, lumen_grow_px=4, lumen_grow_level=0.5, **kw)
    assert len(grown) == 2 and _nearest(grown.xy, void) < 0.6 and _nearest(grown.xy, free) < 0.3
    with pytest.raises(ValueError, match="lumen_grow_px"):
        detect_dog(img, lumen_grow_px=-1, **kw)


def test_depth_test_drops_dark_spots_however_far_beyond_the_lumen():
    img = np.full((40, 60), 120.0)  # gray wall and background
    img[:, :20] = 200.0  # the lumen
    mask = np.zeros(img.shape, bool)
    mask[:, :20] = True
    inside = (10.0, 20.0)
    outside = [(22.5, 8.0), (27.0, 20.0), (33.0, 30.0)]  # 3, 7 and 13 px beyond the lumen
    img = _noisy(_disc_image(img.shape, [inside] + outside, [80] * 4, background=img))
    kw = dict(KW, threshold=0.0, min_snr=8.0, mask=mask, search_margin_px=15)
    every = detect_dog(img, **kw)
    assert all(_nearest(every.xy, c) < 0.3 for c in [inside] + outside)
    kept = detect_dog(img, max_depth=0.5, **kw)
    assert _nearest(kept.xy, inside) < 0.3
    assert all(_nearest(kept.xy, c) > 2 for c in outside)


def test_centroid_refinement_keeps_the_parabola_beyond_the_lumen():
    centre = (21.6, 15.3)  # a void 1.6 px beyond the mask
    img = _noisy(_disc_image((30, 40), [centre], [90]), sigma=1.0)
    mask = np.zeros(img.shape, bool)
    mask[:, :20] = True
    kw = dict(KW, threshold=5.0, mask=mask, search_margin_px=3)
    parabola = detect_dog(img, **kw)
    centroid = detect_dog(img, refine="centroid", **kw)
    assert len(parabola) == len(centroid) == 1
    assert _nearest(centroid.xy, centre) < 0.2
    assert np.allclose(centroid.xy, parabola.xy)


def test_lumen_grow_level_is_checked():
    with pytest.raises(ValueError, match="lumen_grow_level"):
        detect_dog(np.zeros((10, 10)), threshold=1.0, lumen_grow_level=5.0, **KW)
