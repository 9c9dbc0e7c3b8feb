"""The chain: markers found where placed, pass-through of switched-off stages, caching, reasons,
no exceptions on degenerate frames, the detections entry."""

import json

import cv2
import numpy as np
import pytest

from utmr.pipeline import IMAGE_NAMES, Chain, Params
from utmr.pipeline.markers import cut_template, save_template
from utmr.pipeline.schema import STAGE_NAMES
from utmr.pipeline.subpixel import detrended_centroid

SHAPE = (160, 160)


def _centre_x(y):
    return 80 + 25 * np.sin(y / 40)


DOTS = np.array([(_centre_x(y), float(y)) for y in (40, 55, 70, 85, 100)])


def tube_frame(dots=DOTS, seed=0, noise=4.0):
    """A bright curved tube (18 px wide, gray 200 on 30) with dark Gaussian dots (sigma 1.2 px)."""
    rng = np.random.default_rng(seed)
    image = np.full(SHAPE, 30, np.float32)
    ys = np.arange(10, 150)
    pts = np.column_stack([_centre_x(ys), ys]).astype(np.int32)
    cv2.polylines(image, [pts], False, 200, 18)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for x, y in dots:
        image -= 150 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + rng.normal(0, noise, SHAPE)
    return np.clip(image, 0, 255).astype(np.uint8)


def _matched(found, truth, tol):
    d = np.hypot(*(found[:, None, :] - truth[None, :, :]).transpose(2, 0, 1))
    return d.min(axis=0) <= tol, d.min(axis=1) <= tol


def test_markers_found_where_placed_with_blobs():
    result = Chain().run(tube_frame(), spacing_mm=(0.5, 0.5))
    assert result.seed_source == "auto" and result.mask is not None
    assert len(result.markers.xy) == len(DOTS)
    hit, real = _matched(result.markers.xy, DOTS, 0.5)
    assert hit.all() and real.all()
    assert result.wire is not None and len(result.wire.spline_xy) == 10 * (len(DOTS) - 1) + 1
    assert result.walls is not None and result.min_distance_mm is not None
    assert 0 < result.min_distance_mm < 18 * 0.5
    assert result.tip_angle is not None and result.risk_rgb.shape == (len(result.wire.spline_xy) - 1, 3)
    assert set(result.reasons) == {"second_pass", "templates", "dog", "motion", "tracking"}


def test_blob_shape_maxima_reach_the_detector():
    frame = tube_frame()
    chain = Chain(Params.defaults().replace({"blobs.min_inertia": 0.0}))
    assert len(chain.run(frame, spacing_mm=(0.5, 0.5)).blob_candidates) >= len(DOTS)
    # the dots are round (inertia ratio near 1): a maximum of 0.5 keeps none of them
    narrow = chain.run(frame, spacing_mm=(0.5, 0.5), params=chain.params.replace({"blobs.max_inertia": 0.5}))
    assert len(narrow.blob_candidates) == 0 and narrow.reasons["grouping"] == "no marker candidates"


def test_stages_are_timed_with_the_given_clock():
    ticks = iter(range(1000))
    chain = Chain(cache=False, clock=lambda: next(ticks) / 1000.0)  # one millisecond per reading
    result = chain.run(tube_frame(), spacing_mm=(0.5, 0.5))
    assert set(result.timings_ms) == set(STAGE_NAMES)
    assert all(ms == pytest.approx(1.0) for ms in result.timings_ms.values())
    # readings: the start, the first stage's start, one per stage boundary, the end
    assert result.total_ms == pytest.approx(len(STAGE_NAMES) + 2)


def test_markers_found_with_a_template(tmp_path):
    frame = tube_frame()
    path = tmp_path / "t0.png"
    save_template(path, cut_template(frame, DOTS[2], 7))
    params = Params.defaults().replace({
        "templates.templates": [{"path": str(path), "center": list(DOTS[2]), "size": 7}],
        "templates.threshold": 0.6, "blobs.enabled": False,
    })
    result = Chain(params).run(tube_frame(seed=1), spacing_mm=(0.5, 0.5))
    assert len(result.blob_candidates) == 0 and len(result.template_candidates) >= len(DOTS)
    assert set(result.template_candidates.source) == {0}
    hit, real = _matched(result.markers.xy, DOTS, 0.5)
    assert hit.all() and real.all()


def test_explicit_seed_wins_over_preset_seed_and_auto():
    frame = tube_frame()
    chain = Chain(Params.defaults().replace({"mask.seed": [5, 5]}))
    preset = chain.run(frame)
    assert preset.seed_source == "preset" and preset.mask is None
    assert "seed (5, 5)" in preset.reasons["mask"] and "frame" in preset.reasons["mask"]
    assert "mask" in preset.reasons["walls"] and "mask" in preset.reasons["tip"]
    assert "vessel mask" in preset.reasons["blobs"] and len(preset.candidates) == 0
    explicit = chain.run(frame, seed_xy=(float(_centre_x(120)), 120.0))
    assert explicit.seed_source == "argument" and explicit.mask is not None
    assert explicit.mask[120, int(round(_centre_x(120)))]


def test_switched_off_stages_pass_their_input_through():
    frame = tube_frame()
    off = {f"{s}.enabled": False for s in ("slicing", "filter", "edges", "morphology", "mask")}
    result = Chain(Params.defaults().replace(off)).run(frame)
    for name in ("sliced", "filtered", "edges", "morphology", "masked", "second_pass"):
        assert np.array_equal(result.images[name], frame), name
    assert result.mask is None and result.images["mask"] is None
    for stage in ("slicing", "filter", "edges", "morphology", "mask", "second_pass"):
        assert result.reasons[stage] == "switched off"
    on = Chain(Params.defaults().replace({"slicing.offset": 40})).run(frame)
    assert not np.array_equal(on.images["sliced"], frame)
    assert np.array_equal(on.images["masked"][on.mask], on.images["sliced"][on.mask])
    grouping_off = Chain(Params.defaults().replace({"grouping.enabled": False})).run(frame)
    assert len(grouping_off.markers.xy) == len(grouping_off.candidates)


def test_only_downstream_stages_rerun_when_a_downstream_parameter_changes():
    frame = tube_frame()
    chain = Chain()
    first = chain.run(frame)
    assert all(chain.calls[s] == 1 for s in STAGE_NAMES)
    second = chain.run(frame, params=chain.params.replace({"risk.safe_mm": 6.0}))
    assert second.cached == frozenset(STAGE_NAMES) - {"risk"}
    assert chain.calls["risk"] == 2 and chain.calls["walls"] == 1 and chain.calls["slicing"] == 1
    for name in ("sliced", "filtered", "edges", "morphology", "masked"):
        assert second.images[name] is first.images[name]
    assert second.mask is first.mask and second.timings_ms["slicing"] == 0.0
    third = chain.run(frame, params=chain.params.replace({"edges.low_threshold": 20.0}))
    assert {"slicing", "filter"} <= third.cached and "edges" not in third.cached and "mask" not in third.cached
    assert chain.calls["edges"] == 2 and chain.calls["mask"] == 2
    chain.run(tube_frame(seed=5))
    assert chain.calls["slicing"] == 2
    uncached = Chain(cache=False)
    uncached.run(frame)
    uncached.run(frame)
    assert uncached.calls["slicing"] == 2


def test_a_new_seed_reruns_the_mask_and_after_only():
    frame = tube_frame()
    chain = Chain()
    chain.run(frame, seed_xy=(float(_centre_x(60)), 60.0))
    again = chain.run(frame, seed_xy=(float(_centre_x(120)), 120.0))
    assert {"slicing", "filter", "edges", "morphology"} <= again.cached and "mask" not in again.cached


@pytest.mark.parametrize("value", [0, 255, 128])
def test_never_raises_on_flat_frames_and_says_why(value):
    result = Chain().run(np.full(SHAPE, value, np.uint8))
    assert result.mask is None and "mask" in result.reasons
    assert len(result.markers.xy) == 0 and result.wire is None
    for stage in ("wire", "walls", "tip", "risk"):
        assert stage in result.reasons
    for name in IMAGE_NAMES:
        image = result.images[name]
        assert image is None or image.dtype == np.uint8
    entry = result.to_frame_entry()
    assert entry["points"] == [] and entry["tip"] is None and entry["tip_angle_deg"] is None
    json.dumps(entry)


def test_random_noise_and_tiny_frames_do_not_raise():
    rng = np.random.default_rng(3)
    for shape in ((160, 160), (7, 9), (1, 1)):
        Chain().run((rng.random(shape) * 255).astype(np.uint8))


def test_refuses_non_uint8_frames():
    with pytest.raises(TypeError, match="2-D uint8"):
        Chain().run(np.zeros(SHAPE, np.float32))


def test_frame_entry_and_result_fields():
    result = Chain().run(tube_frame(), spacing_mm=(0.5, 0.5), frame_index=7)
    entry = result.to_frame_entry()
    assert result.frame_index == 7 and result.params == Params.defaults()
    assert set(entry) == {"points", "confidence", "recovered", "tip", "spline", "wall_distance_mm", "tip_angle_deg",
                          "seconds"}
    assert entry["recovered"] == [False] * len(entry["points"])
    assert entry["points"][0] == entry["tip"] and len(entry["points"]) == len(DOTS)
    assert len(entry["spline"]) == len(entry["wall_distance_mm"]) == 41
    assert entry["seconds"] > 0 and len(entry["confidence"]) == len(DOTS)
    assert set(result.timings_ms) == set(STAGE_NAMES)
    assert result.histogram.shape == (256,)
    assert list(result.images) == list(IMAGE_NAMES)
    assert not result.images.is_made("overlay")
    overlay = result.images["overlay"]
    assert overlay.shape == SHAPE + (3,) and result.images.is_made("overlay")
    json.dumps(entry)


def test_kcl_preset_on_the_real_series_finds_markers_early_and_none_late(kcl_series):
    from utmr.pipeline import load_preset
    from utmr.resources import preset_path
    from utmr.scan import read_scan

    scan = read_scan(kcl_series)
    chain = Chain(load_preset(preset_path("kcl")), cache=False)

    def found(index):
        result = chain.run(scan.display(index), spacing_mm=scan.pixel_spacing_mm)
        assert result.mask is not None, index
        return result.detected_xy

    early = found(0)
    assert len(early) >= 2
    # The two upper markers of the first frame, where they are seen (x, y px).
    for xy in ((167.7, 152.3), (163.3, 173.0)):
        assert np.hypot(*(early - xy).T).min() < 1.5
    assert sum(len(found(i)) > 0 for i in range(18, 28)) >= 6
    assert all(len(found(i)) == 0 for i in range(50, 100, 7))


def test_values_with_equal_python_hashes_still_invalidate_the_cache():
    # hash(-1) == hash(-2) in CPython; the cache must compare values, not hashes.
    frame = tube_frame()
    chain = Chain(Params.defaults().replace({"slicing.offset": -1}))
    first = chain.run(frame)
    second = chain.run(frame, params=chain.params.replace({"slicing.offset": -2}))
    assert "slicing" not in second.cached
    assert np.array_equal(second.images["sliced"].astype(int), first.images["sliced"].astype(int) - (frame > 1))


def test_main_chain_is_the_largest_linked_group_then_the_best_scored_then_the_first():
    from utmr.pipeline.chain import main_chain

    # three groups linked by gaps <= 10 px: {0, 1, 4} (a chain through 4), {2, 3}, {5}
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [100.0, 0.0], [108.0, 0.0], [10.0, 0.0], [200.0, 0.0]])
    score = np.array([0.1, 0.1, 0.9, 0.9, 0.1, 0.5])
    np.testing.assert_array_equal(main_chain(xy, score, max_gap_px=10.0), [0, 1, 4])
    # a gap of exactly the limit links; on equal sizes the higher total score wins
    np.testing.assert_array_equal(main_chain(xy[[0, 4, 2, 3]], score[[0, 4, 2, 3]], max_gap_px=10.0), [2, 3])
    # on equal sizes and totals the group holding the lowest index wins
    np.testing.assert_array_equal(main_chain(xy[[2, 3, 0, 4]], np.ones(4), max_gap_px=10.0), [0, 1])
    assert len(main_chain(np.zeros((0, 2)), np.zeros(0), max_gap_px=10.0)) == 0
    np.testing.assert_array_equal(main_chain(xy[:1], score[:1], max_gap_px=10.0), [0])


def test_off_path_markers_kept_or_dropped():
    # four dots down the tube and a fifth 7 px beside the second: a side branch of the ordering tree
    side = (DOTS[1][0] - 7.0, DOTS[1][1])
    dots = np.vstack([DOTS[:4], [side]])
    frame = tube_frame(dots)
    kept = Chain().run(frame)
    assert len(kept.markers.xy) == 5 and len(kept.detected_xy) == 5
    assert len(kept.wire.markers_xy) == 4
    dropped = Chain(Params.defaults().replace({"wire.off_path": "drop"})).run(frame)
    assert len(dropped.detected_xy) == 4
    on_wire, _ = _matched(dropped.detected_xy, DOTS[:4], 1.0)
    assert on_wire.all()
    assert np.allclose(dropped.detected_xy, dropped.wire.markers_xy)


def test_bright_rim_growth_moves_the_walls_not_the_candidates():
    frame = tube_frame()
    plain = Chain().run(frame)
    grown = Chain(Params.defaults().replace({"mask.bright_grow_px": 2, "mask.bright_level": 0.4})).run(frame)
    assert grown.mask.sum() > plain.mask.sum() and not (plain.mask & ~grown.mask).any()
    # the rim: pixels at least 40 % of the lumen's median gray level in the filtered frame
    assert np.array_equal(grown.blob_candidates.xy, plain.blob_candidates.xy)
    assert np.array_equal(grown.detected_xy, plain.detected_xy)
    reached = np.isfinite(plain.walls.distance_px) & np.isfinite(grown.walls.distance_px)
    assert np.all(grown.walls.distance_px[reached] >= plain.walls.distance_px[reached])
    assert np.mean(grown.walls.distance_px[reached] - plain.walls.distance_px[reached]) > 0.5


def test_candidates_image_colours_each_source():
    from utmr.pipeline.dog import DOG_SOURCE
    from utmr.pipeline.markers import BLOB_SOURCE, Candidates
    from utmr.pipeline.motion import MOTION_SOURCE
    from utmr.pipeline.result import BLOB_COLOR, DOG_COLOR, MOTION_COLOR, TEMPLATE_COLORS, draw_candidates

    image = np.zeros((40, 60), np.uint8)
    centres = np.array([[8.0, 20.0], [22.0, 20.0], [36.0, 20.0], [50.0, 20.0]])
    cands = Candidates(xy=centres, score=np.ones(4), source=np.array([BLOB_SOURCE, DOG_SOURCE, MOTION_SOURCE, 2]),
                       size_px=np.full(4, 8.0))
    assert len({DOG_COLOR, BLOB_COLOR, MOTION_COLOR, *TEMPLATE_COLORS}) == 7
    rgb = draw_candidates(image, cands).astype(int)
    for (x, y), colour in zip(centres.astype(int), (BLOB_COLOR, DOG_COLOR, MOTION_COLOR, TEMPLATE_COLORS[2])):
        window = rgb[y - 6:y + 7, x - 6:x + 7].reshape(-1, 3)
        lit = window[window.max(axis=1) >= 128]
        assert len(lit) > 10
        # anti-aliased circle on black: every well-lit pixel is a shade of the source's colour
        shade = lit / lit.max(axis=1, keepdims=True)
        assert np.allclose(shade, np.array(colour) / max(colour), atol=0.06)


def test_detrended_refinement_moves_the_grouped_markers_and_reruns_only_from_grouping():
    frame = tube_frame()
    chain = Chain()
    plain = chain.run(frame)
    refine = {"grouping.refine": "detrended_centroid", "grouping.refine_radius_px": 1.5,
              "grouping.refine_ring_width_px": 2.0}
    moved = chain.run(frame, params=chain.params.replace(refine))
    assert {"mask", "blobs", "dog"} <= moved.cached and "grouping" not in moved.cached
    expected = detrended_centroid(frame, plain.markers.xy, lumen=plain.mask, radius_px=1.5, ring_width_px=2.0).xy
    assert np.allclose(moved.markers.xy, expected[np.lexsort((expected[:, 0], expected[:, 1]))])
    assert not np.array_equal(moved.markers.xy, plain.markers.xy)
    hit, real = _matched(moved.markers.xy, DOTS, 0.3)
    assert hit.all() and real.all()
    assert np.allclose(moved.wire.markers_xy, moved.detected_xy)


def band_frame(dots, noise=3.0):
    """A bright vertical band (x 40-120 px, gray 200 on 30) with dark Gaussian dots (sigma 1.2 px)."""
    rng = np.random.default_rng(1)
    image = np.full(SHAPE, 30, np.float32)
    image[5:155, 40:121] = 200
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for x, y in dots:
        image -= 150 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + rng.normal(0, noise, SHAPE)
    return np.clip(image, 0, 255).astype(np.uint8)


def test_wire_ends_parameter_reaches_the_wire_stage():
    # dots straight down x = 80; a false one off to the side hangs, in the ordering tree, from
    # the next-to-last dot, farther from it than the last dot
    wire_dots = np.array([[80.0, y] for y in (30, 50, 70, 90, 110)])
    frame = band_frame(np.vstack([wire_dots, [[112.0, 96.0]]]))
    base = Params.defaults().replace({"wire.off_path": "drop"})
    chain = Chain(base)
    farthest = chain.run(frame)
    assert len(farthest.markers.xy) == 6
    assert not _matched(farthest.detected_xy, wire_dots, 1.0)[1].all()
    straightest = chain.run(frame, params=base.replace({"wire.ends": "straightest"}))
    assert {"grouping", "mask"} <= straightest.cached and "wire" not in straightest.cached
    hit, real = _matched(straightest.detected_xy, wire_dots, 1.0)
    assert hit.all() and real.all()


def test_refinement_drops_markers_on_dark_lines_when_asked():
    # the tube's dots and a short dark streak across the lumen that the blob stage takes for a marker
    frame = tube_frame().astype(np.float32)
    y0 = 120
    x0 = _centre_x(y0)
    frame[y0, int(x0) - 3:int(x0) + 4] -= 90
    frame = np.clip(frame, 0, 255).astype(np.uint8)
    base = Params.defaults().replace({"grouping.refine": "detrended_centroid", "blobs.min_inertia": 0.0,
                                      "blobs.min_circularity": 0.1, "blobs.min_convexity": 0.1})
    kept = Chain(base).run(frame)
    streak = [i for i, (x, y) in enumerate(kept.markers.xy) if abs(y - y0) < 1.5]
    assert streak, "the streak is a candidate marker"
    dropped = Chain(base.replace({"grouping.refine_min_roundness": 0.4})).run(frame)
    assert not any(abs(y - y0) < 1.5 for _, y in dropped.markers.xy)
    hit, _ = _matched(dropped.markers.xy, DOTS, 0.5)
    assert hit.all()
    nothing_round = Chain(base.replace({"grouping.refine_min_roundness": 1.0})).run(frame)
    assert len(nothing_round.markers.xy) == 0
    assert nothing_round.reasons["grouping"] == "no marker passed the round-void test"
