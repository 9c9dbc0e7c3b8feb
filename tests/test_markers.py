"""Known-answer tests for stage 7 (utmr.pipeline.markers): dark discs at known sub-pixel
positions in a bright field."""

import cv2
import numpy as np
import pytest

from utmr.errors import UtmrError
from utmr.pipeline.markers import (
    BLOB_SOURCE,
    Candidates,
    cut_template,
    detect_blobs,
    grown_box,
    load_template,
    mask_bbox,
    match_templates,
    normalised_correlation,
    refine_dark_centroid,
    save_template,
)

BRIGHT, DARK = 200.0, 30.0
BLOB_PARAMS = dict(
    min_threshold=10, max_threshold=200, threshold_step=10, min_area=3, max_area=150,
    min_circularity=0.6, min_convexity=0.8, min_inertia=0.4,
)


def render_discs(shape, centres, radii, depths=None, noise=0.0, seed=0):
    """Bright field with dark anti-aliased discs (4 x 4 supersampling) at sub-pixel centres."""
    h, w = shape
    ss = 4
    off = (np.arange(ss) + 0.5) / ss - 0.5
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    img = np.full(shape, BRIGHT)
    depths = [BRIGHT - DARK] * len(centres) if depths is None else depths
    for (cx, cy), r, depth in zip(centres, radii, depths):
        cover = np.zeros(shape)
        for oy in off:
            for ox in off:
                cover += (xx + ox - cx) ** 2 + (yy + oy - cy) ** 2 <= r * r
        img -= depth * cover / ss**2
    img += np.random.default_rng(seed).normal(0.0, noise, shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def row_of_discs(n=8, seed=3, y=30.0, spacing=25.0):
    rng = np.random.default_rng(seed)
    return np.array([(20 + spacing * i + rng.uniform(0, 1), y + rng.uniform(0, 1)) for i in range(n)])


def nearest(found_xy, truth_xy):
    """For each truth point, the distance to the nearest found point."""
    d = np.hypot(*(found_xy[:, None, :] - truth_xy[None, :, :]).transpose(2, 0, 1))
    return d.min(axis=0), d.min(axis=1)


@pytest.fixture(scope="module")
def discs():
    centres = row_of_discs()
    return render_discs((64, 230), centres, [2.2] * len(centres), noise=2.0, seed=1), centres


def test_template_cut_from_one_disc_finds_all_to_sub_pixel(discs):
    img, centres = discs
    template = cut_template(img, centres[0], 9)
    found = match_templates(img, [template], threshold=0.8)
    to_truth, to_found = nearest(found.xy, centres)
    assert to_truth.max() <= 0.15
    assert to_found.max() <= 1.0, "a candidate away from every disc"
    assert np.all(found.source == 0)
    assert np.all((found.score >= 0.8) & (found.score <= 1.0))
    assert np.allclose(found.size_px, 2 * 2.2, atol=0.6)


def test_refine_removes_the_offset_of_a_badly_centred_template(discs):
    img, centres = discs
    off = np.array([0.6, -0.5])
    template = cut_template(img, centres[0] + off, 9)
    plain = match_templates(img, [template], threshold=0.7)
    to_truth, _ = nearest(plain.xy, centres)
    assert to_truth.min() > 0.5, "the template's offset carries over to every match"
    mask = np.ones(img.shape, bool)
    refined = match_templates(img, [template], threshold=0.7, refine=True, mask=mask)
    assert nearest(refined.xy, centres)[0].max() <= 0.15
    assert np.array_equal(refined.score, plain.score)


def test_template_threshold_excludes_weak_voids():
    centres = row_of_discs(n=4)
    faint = np.array([[110.3, 50.6]])
    img = render_discs((64, 230), np.vstack([centres, faint]), [2.2] * 5, depths=[170] * 4 + [8], noise=3.0)
    template = cut_template(render_discs((15, 15), [(7.0, 7.0)], [2.2]), (7.0, 7.0), 9)
    loose = match_templates(img, [template], threshold=0.3)
    assert nearest(loose.xy, faint)[0][0] < 1.0, "the faint void should be a weak candidate"
    strict = match_templates(img, [template], threshold=0.8)
    assert nearest(strict.xy, centres)[0].max() <= 0.15
    assert nearest(strict.xy, faint)[0][0] > 5.0


def test_template_roi_limits_the_search(discs):
    img, centres = discs
    template = cut_template(img, centres[0], 9)
    roi = (60, 0, 150, 64)
    found = match_templates(img, [template], threshold=0.8, roi=roi)
    inside = (centres[:, 0] >= 60) & (centres[:, 0] < 150)
    assert 0 < inside.sum() < len(centres)
    assert np.all((found.xy[:, 0] >= 59.5) & (found.xy[:, 0] < 149.5))
    assert nearest(found.xy, centres[inside])[0].max() <= 0.15


def test_several_templates_keep_their_index(discs):
    img, centres = discs
    templates = [cut_template(img, centres[0], 9), cut_template(img, centres[3], 7)]
    found = match_templates(img, templates, threshold=0.8)
    for index in (0, 1):
        assert nearest(found.xy[found.source == index], centres)[0].max() <= 0.15


def _textured_discs(seed):
    """Discs of several sizes and depths in a noisy, blurred, uneven field (many windows that
    correlate a little with a void), uint8."""
    rng = np.random.default_rng(seed)
    centres = np.column_stack([rng.uniform(8, 150, 14), rng.uniform(8, 70, 14)])
    img = render_discs((80, 160), centres, rng.uniform(1.6, 3.2, 14), depths=rng.uniform(40, 170, 14),
                       noise=6.0, seed=seed).astype(np.float32)
    img += 25 * np.sin(np.arange(160) / 13.0)[None, :]
    return np.clip(cv2.GaussianBlur(img, (0, 0), 0.8), 0, 255).astype(np.uint8), centres


@pytest.mark.parametrize("seed, threshold", [(1, 0.9), (2, 0.8), (3, 0.6)])
def test_screened_templates_give_what_each_template_gives_alone(seed, threshold):
    img, centres = _textured_discs(seed)
    templates = [cut_template(img, centres[i], 9) for i in range(4)]
    together = match_templates(img, templates, threshold=threshold, roi=(5, 5, 150, 75))
    assert len(together) >= 4
    for index, template in enumerate(templates):
        alone = match_templates(img, [template], threshold=threshold, roi=(5, 5, 150, 75))
        mine = together.source == index
        assert mine.sum() == len(alone)
        # float32 rounding, magnified by the parabola on a flat peak
        np.testing.assert_allclose(together.xy[mine], alone.xy, atol=2e-3)
        np.testing.assert_allclose(together.score[mine], alone.score, atol=5e-5)


def test_screened_maps_are_exact_at_and_around_every_high_pixel():
    from utmr.pipeline.markers import _ncc, _prepared, _screened

    img, centres = _textured_discs(4)
    group = [_prepared(cut_template(img, centres[i], 9)) for i in range(3)]
    crop = img.astype(np.float32)
    threshold = 0.7
    screened = _screened(crop, group, threshold, {})
    for template, got in zip(group, screened):
        full = _ncc(crop, template, {})
        high = (full >= threshold).view(np.uint8)
        needed = cv2.dilate(high, np.ones((3, 3), np.uint8)).view(bool)
        assert high.any() and np.isfinite(got[needed]).all()
        known = np.isfinite(got)
        assert np.abs(got[known] - full[known]).max() < 1e-5
        assert (full[~known] < threshold).all() and known.mean() < 0.5


def test_screening_keeps_flat_windows_for_a_threshold_of_zero_or_less():
    from utmr.pipeline.markers import _ncc, _prepared, _screened

    img = np.full((40, 60), 200, np.uint8)
    img[:, 40:] = np.tile(np.array([0, 255], np.uint8), 10)[None, :]  # large variances: a higher floor
    img[20, 15] = 201  # windows over it vary, but less than the floor: flat, correlation 0
    yy, xx = np.mgrid[:9, :9]
    voids = [200 - 120 * np.exp(-((xx - 4) ** 2 + (yy - 4) ** 2) / 4.0),
             200 - 120 * np.exp(-((xx - 4.4) ** 2 + (yy - 4) ** 2) / 5.0)]
    group = [_prepared(v.astype(np.uint8)) for v in voids]
    crop = img.astype(np.float32)
    for threshold in (0.0, -0.2):
        for template, got in zip(group, _screened(crop, group, threshold, {})):
            full = _ncc(crop, template, {})
            assert np.isfinite(got[full >= threshold]).all()
        together = match_templates(img, [v.astype(np.uint8) for v in voids], threshold=threshold)
        assert np.isfinite(together.xy).all()
        assert len(together) == sum(len(match_templates(img, [v.astype(np.uint8)], threshold=threshold))
                                    for v in voids)


def test_plateau_peaks_gives_one_pixel_per_touching_group_in_row_order():
    from utmr.pipeline.markers import plateau_peaks

    peaks = np.zeros((6, 7), bool)
    peaks[0, 6] = peaks[1, 0] = True  # flat neighbours across a row's end, not 8-neighbours
    peaks[3, 2] = peaks[4, 3] = peaks[4, 1] = True  # one group (diagonal neighbours)
    peaks[5, 6] = True
    np.testing.assert_array_equal(plateau_peaks(peaks), [6, 7, 23, 41])
    lone = np.zeros((6, 7), bool)
    lone[[0, 2, 2, 5], [3, 0, 5, 6]] = True  # none touch: no labelling needed, the same answer
    np.testing.assert_array_equal(plateau_peaks(lone), np.flatnonzero(lone))
    rng = np.random.default_rng(0)
    for _ in range(200):
        random = rng.random((12, 15)) < 0.08
        _, labels = cv2.connectedComponents(random.view(np.uint8), connectivity=8)
        flat = np.flatnonzero(random)
        firsts = sorted(flat[labels.ravel()[flat] == k].min() for k in np.unique(labels.ravel()[flat]))
        np.testing.assert_array_equal(plateau_peaks(random), firsts)


def test_flat_or_even_templates_are_refused(discs):
    img, _ = discs
    with pytest.raises(ValueError, match="flat"):
        match_templates(img, [np.full((5, 5), 7, np.uint8)], threshold=0.5)
    with pytest.raises(ValueError, match="odd"):
        match_templates(img, [np.zeros((4, 5), np.uint8)], threshold=0.5)


@pytest.mark.parametrize("size", [5, 9, 11, 13])
def test_normalised_correlation_equals_opencv(size):
    rng = np.random.default_rng(size)
    img = cv2.GaussianBlur(rng.integers(0, 255, (60, 70)).astype(np.uint8), (5, 5), 1.0)
    template = img[20 : 20 + size, 30 : 30 + size].copy()
    expected = cv2.matchTemplate(img, template, cv2.TM_CCOEFF_NORMED)
    got = normalised_correlation(img, template)
    assert got.shape == expected.shape
    assert np.abs(got - expected).max() < 1e-4
    assert got[20, 30] == pytest.approx(1.0, abs=1e-4)


def test_blobs_found_to_sub_pixel_with_sizes_and_depth_scores(discs):
    img, centres = discs
    found = detect_blobs(img, **BLOB_PARAMS)
    to_truth, to_found = nearest(found.xy, centres)
    assert len(found) == len(centres)
    assert to_truth.max() <= 0.15
    assert np.all(found.source == BLOB_SOURCE)
    assert np.allclose(found.size_px, 4.4, atol=1.5)
    assert np.allclose(found.score, (BRIGHT - DARK) / BRIGHT, atol=0.08)


def test_blob_score_follows_void_depth():
    centres = row_of_discs(n=3)
    img = render_discs((64, 120), centres, [2.5] * 3, depths=[60, 120, 180])
    found = detect_blobs(img, **BLOB_PARAMS)
    order = np.argsort(found.xy[:, 0])
    assert np.allclose(found.score[order], np.array([60, 120, 180]) / BRIGHT, atol=0.08)


def test_blob_roi_and_mask(discs):
    img, centres = discs
    roi_found = detect_blobs(img, **BLOB_PARAMS, roi=(60, 0, 150, 64))
    inside = (centres[:, 0] >= 60) & (centres[:, 0] < 150)
    assert len(roi_found) == inside.sum()
    assert nearest(roi_found.xy, centres[inside])[0].max() <= 0.15

    mask = np.zeros(img.shape, bool)
    mask[:, :100] = True
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    for cx, cy in centres[:2]:  # the lumen mask without its voids: holes still count as inside
        mask[(xx - cx) ** 2 + (yy - cy) ** 2 <= 3.5**2] = False
    masked = detect_blobs(img, **BLOB_PARAMS, mask=mask)
    keep = centres[:, 0] < 100
    assert len(masked) == keep.sum()
    assert nearest(masked.xy, centres[keep])[0].max() <= 0.15


def render_ellipses(shape, centres, axes):
    """Bright field with dark filled ellipses (half axes ``(a, b)`` px) at integer centres."""
    img = np.full(shape, BRIGHT, np.uint8)
    for (cx, cy), (a, b) in zip(centres, axes):
        cv2.ellipse(img, (int(cx), int(cy)), (int(a), int(b)), 0, 0, 360, int(DARK), -1)
    return img


def test_blob_shape_ranges_keep_only_the_blobs_inside_them():
    centres = [(20, 30), (50, 30), (80, 30), (110, 30)]
    axes = [(4, 4), (6, 2), (4, 4), (6, 2)]  # round (inertia ~1) and elongated (inertia ~0.1)
    img = render_ellipses((60, 130), centres, axes)
    params = dict(BLOB_PARAMS, min_circularity=0.0, min_convexity=0.0, min_inertia=0.0)
    every = detect_blobs(img, **params)
    assert sorted(np.rint(every.xy[:, 0]).astype(int).tolist()) == [20, 50, 80, 110]
    # the default maxima (1) are no limit: convex blobs (convexity exactly 1) are kept
    assert len(detect_blobs(img, **params, max_circularity=1.0, max_convexity=1.0, max_inertia=1.0)) == 4
    elongated = detect_blobs(img, **params, max_inertia=0.5)
    assert sorted(np.rint(elongated.xy[:, 0]).astype(int).tolist()) == [50, 110]
    round_ = detect_blobs(img, **dict(params, min_inertia=0.5))
    assert sorted(np.rint(round_.xy[:, 0]).astype(int).tolist()) == [20, 80]
    assert len(detect_blobs(img, **params, max_circularity=0.3)) == 0
    assert len(detect_blobs(img, **params, max_convexity=0.5)) == 0
    with pytest.raises(ValueError, match="inertia needs 0 <= minimum <= maximum"):
        detect_blobs(img, **dict(params, min_inertia=0.6), max_inertia=0.5)


def test_thresholds_outside_the_image_levels_change_nothing(discs):
    img, _ = discs
    lifted = (img // 2 + 100).astype(np.uint8)  # every level in 100 .. 227
    wide = detect_blobs(lifted, **dict(BLOB_PARAMS, min_threshold=0, max_threshold=250, threshold_step=10))
    narrow = detect_blobs(lifted, **dict(BLOB_PARAMS, min_threshold=100, max_threshold=230, threshold_step=10))
    assert len(wide) == len(narrow) == 8
    for field in ("xy", "score", "size_px"):
        assert np.array_equal(getattr(wide, field), getattr(narrow, field)), field
    assert len(detect_blobs(np.full((40, 40), 150, np.uint8), **BLOB_PARAMS)) == 0


def test_refine_dark_centroid_recovers_centre_from_a_poor_start():
    centre = np.array([[30.37, 21.81]])
    img = render_discs((45, 60), centre, [2.8])
    xy, score = refine_dark_centroid(img, centre + [[0.9, -0.8]], np.array([5.6]))
    assert np.hypot(*(xy - centre)[0]) <= 0.1
    assert score[0] == pytest.approx((BRIGHT - DARK) / BRIGHT, abs=0.05)


def test_cut_template_is_centred_on_the_sub_pixel_point():
    centre = (20.3, 17.6)
    img = render_discs((40, 40), [centre], [2.5])
    t = cut_template(img, centre, 11)
    assert t.shape == (11, 11) and t.dtype == np.uint8
    dark = np.maximum(BRIGHT - t.astype(float) - 5.0, 0.0)
    yy, xx = np.mgrid[0:11, 0:11]
    assert (dark * xx).sum() / dark.sum() == pytest.approx(5.0, abs=0.06)
    assert (dark * yy).sum() / dark.sum() == pytest.approx(5.0, abs=0.06)


@pytest.mark.parametrize("size", [4, 1, 6.5])
def test_cut_template_refuses_bad_sizes(size):
    with pytest.raises(ValueError, match="odd"):
        cut_template(np.zeros((30, 30), np.uint8), (15, 15), size)


def test_cut_template_refuses_the_border():
    with pytest.raises(ValueError, match="outside"):
        cut_template(np.zeros((30, 30), np.uint8), (3.5, 15), 9)
    with pytest.raises(ValueError, match="outside"):
        cut_template(np.zeros((30, 30), np.uint8), (15, 26), 9)


def test_template_png_round_trip_and_refusals(tmp_path):
    t = (np.arange(63) * 4).astype(np.uint8).reshape(7, 9)
    path = tmp_path / "templates" / "tip.png"
    save_template(path, t)
    assert np.array_equal(load_template(path), t)
    with pytest.raises(UtmrError, match="already exists"):
        save_template(path, t)
    save_template(path, 255 - t, force=True)
    assert np.array_equal(load_template(path), 255 - t)
    with pytest.raises(UtmrError, match="missing.png"):
        load_template(tmp_path / "missing.png")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(UtmrError, match="junk.png"):
        load_template(tmp_path / "junk.png")
    ok, buf = cv2.imencode(".png", np.zeros((4, 5), np.uint8))
    (tmp_path / "even.png").write_bytes(buf.tobytes())
    with pytest.raises(UtmrError, match="odd"):
        load_template(tmp_path / "even.png")


def test_mask_bbox():
    mask = np.zeros((50, 60), bool)
    mask[10:20, 30:41] = True
    assert mask_bbox(mask) == (30, 10, 41, 20)
    assert mask_bbox(mask, margin_px=5) == (25, 5, 46, 25)
    assert mask_bbox(mask, margin_px=40) == (0, 0, 60, 50)
    assert grown_box(mask_bbox(mask), 5, mask.shape) == mask_bbox(mask, margin_px=5)
    assert grown_box((30, 10, 41, 20), 40, mask.shape) == (0, 0, 60, 50)
    assert mask_bbox(np.zeros((5, 5), bool)) is None


def test_candidates_concat_and_validation():
    a = Candidates(xy=np.array([[1.0, 2.0]]), score=np.array([0.5]), source=np.array([0]), size_px=np.array([3.0]))
    both = Candidates.concat(a, Candidates.empty(), a)
    assert len(both) == 2 and both.xy.shape == (2, 2)
    assert len(Candidates.concat()) == 0
    with pytest.raises(ValueError, match="disagree"):
        Candidates(xy=np.zeros((2, 2)), score=np.zeros(1), source=np.zeros(1, int), size_px=np.zeros(1))
