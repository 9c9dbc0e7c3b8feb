"""The search window of stages 2-5: its box, reach and trust test, and the chain with it (on these
tubes and on the real series the same mask and markers as on the whole frame; the whole frame
again when the fill comes too near the window's edge, with an automatic seed, or without a
previous frame)."""

import cv2
import numpy as np
import pytest

from utmr.pipeline import Chain, Params
from utmr.pipeline.history import prior_frames
from utmr.pipeline.schema import MorphOp
from utmr.pipeline.search_window import contains_point, front_reach_px, holds, union, window_box
from utmr.pipeline.tracking import VESSEL_BOXES

SHAPE = (256, 256)
DOTS = ((128.0, 90.0), (129.0, 110.0), (130.0, 130.0))


def tube(top=70, bottom=150, seed=0):
    """A bright vertical tube (16 px wide, gray 200 on 30, rows ``top`` .. ``bottom``) with dark
    dots (sigma 1.2 px) at :data:`DOTS`, blurred a little, with noise (sd 3)."""
    rng = np.random.default_rng(seed)
    image = np.full(SHAPE, 30, np.float32)
    cv2.line(image, (128, top), (130, bottom), 200, 16)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for x, y in DOTS:
        image -= 150 * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + rng.normal(0, 3.0, SHAPE)
    return np.clip(image, 0, 255).astype(np.uint8)


def params(window_px=16, seed=(129.0, 100.0)):
    return Params.defaults().replace({"mask.seed": seed, "mask.window_px": window_px})


def run_pair(frames, window_px=16, seed=(129.0, 100.0)):
    """Each frame through a chain with the window and one without, in order with priors."""
    out = []
    for p in (params(window_px, seed), params(0, seed)):
        chain, result, results = Chain(p, cache=False), None, []
        for index, frame in enumerate(frames):
            result = chain.run(frame, spacing_mm=(0.5, 0.5), frame_index=index,
                               previous=None if result is None else result.track)
            results.append(result)
        out.append(results)
    return out


def test_window_box_grows_by_the_margin_to_dft_lengths_and_to_whole_axes():
    assert window_box((100, 100, 140, 160), 10, (256, 256)) == (90, 90, 150, 170)  # 60 and 80: DFT lengths
    assert window_box((100, 100, 141, 160), 10, (256, 256)) == (90, 90, 154, 170)  # 61 -> 64
    x0, y0, x1, y1 = window_box((5, 100, 40, 160), 10, (256, 256))
    assert (x0, x1) == (0, 256) and (y0, y1) == (90, 170)  # reaches the left border: whole axis
    assert window_box((5, 5, 250, 250), 10, (256, 256)) is None


def test_front_reach_counts_the_filter_canny_and_each_operation():
    assert front_reach_px(sigma_px=2.9, aperture=3, ops=[MorphOp("close", 9, "ellipse")]) == 13 + 2 + 8
    assert front_reach_px(sigma_px=None, aperture=None, ops=[MorphOp("dilate", 5, "rect")]) == 2
    assert front_reach_px(sigma_px=1.0, aperture=7, ops=[]) == 5 + 4
    assert front_reach_px(sigma_px=None, aperture=None, ops=[MorphOp("tophat", 7, "cross")]) == 6


def test_holds_needs_the_reach_inside_every_side_of_an_axis_not_spanned_whole():
    window = (50, 60, 150, 200)
    assert holds((60, 70, 140, 190), window, (256, 256), 10)
    assert not holds((59, 70, 140, 190), window, (256, 256), 10)
    assert not holds((60, 70, 140, 191), window, (256, 256), 10)
    # along a whole axis the window's wrap-around is the frame's: no reach needed there
    assert holds((0, 70, 256, 190), (0, 60, 256, 200), (256, 256), 10)
    # a side on the frame's border still needs it when the axis is not whole
    assert not holds((60, 195, 140, 256), (50, 150, 150, 256), (256, 256), 10)


def test_union_and_contains_point():
    assert union([(10, 20, 30, 40), (5, 25, 28, 50)]) == (5, 20, 30, 50)
    assert contains_point((10, 20, 30, 40), (29.4, 20.0))
    assert not contains_point((10, 20, 30, 40), (29.5, 20.0))


def test_chain_in_the_window_gives_the_whole_frame_mask_and_markers():
    frames = [tube(seed=i) for i in range(4)]
    windowed, whole = run_pair(frames)
    assert windowed[0].window is None  # no previous frame
    for a, b in zip(windowed[1:], whole[1:]):
        assert a.window is not None and b.window is None
        x0, y0, x1, y1 = a.window
        assert (x1 - x0) * (y1 - y0) < 0.5 * SHAPE[0] * SHAPE[1]
        np.testing.assert_array_equal(a.mask, b.mask)
        np.testing.assert_array_equal(a.markers.xy, b.markers.xy)
        assert len(a.markers.xy) == len(DOTS)
        filtered, edges = a.images["filtered"], a.images["edges"]
        outside = np.ones(SHAPE, bool)
        outside[y0:y1, x0:x1] = False
        assert not filtered[outside].any() and not edges[outside].any()
        # away from the window's edge the filter agrees to within rounding (a DFT of another length)
        inner = (slice(y0 + 12, y1 - 12), slice(x0 + 12, x1 - 12))
        diff = np.abs(filtered[inner].astype(int) - b.images["filtered"][inner])
        assert diff.max() <= 1 and np.count_nonzero(diff) <= 0.01 * diff.size


def test_a_fill_reaching_the_window_edge_runs_the_whole_frame_again():
    frames = [tube(seed=0), tube(seed=1), tube(top=30, bottom=220, seed=2)]  # the tube grows
    windowed, whole = run_pair(frames)
    grown, reference = windowed[2], whole[2]
    assert windowed[1].window is not None
    assert grown.window is None
    np.testing.assert_array_equal(grown.mask, reference.mask)
    np.testing.assert_array_equal(grown.markers.xy, reference.markers.xy)
    for name in ("filtered", "edges", "morphology"):  # the images are the whole frame's run
        np.testing.assert_array_equal(grown.images[name], reference.images[name])
    assert grown.bbox[1] <= 35 and grown.bbox[3] >= 215


def test_no_window_with_an_automatic_seed_or_a_seed_outside_it():
    frames = [tube(seed=i) for i in range(3)]
    auto, _ = run_pair(frames, seed=None)
    assert all(r.window is None for r in auto) and auto[2].seed_source == "auto"
    chain = Chain(params(), cache=False)
    first = chain.run(frames[0], spacing_mm=(0.5, 0.5), frame_index=0)
    far = chain.run(frames[1], spacing_mm=(0.5, 0.5), frame_index=1, previous=first.track, seed_xy=(10.0, 10.0))
    assert far.window is None


def test_track_keeps_the_latest_fill_boxes_and_a_failed_fill_adds_none():
    chain = Chain(params(), cache=False)
    result = None
    for index in range(VESSEL_BOXES + 3):
        result = chain.run(tube(seed=index), spacing_mm=(0.5, 0.5), frame_index=index,
                           previous=None if result is None else result.track)
    boxes = result.track.vessel_boxes
    assert len(boxes) == VESSEL_BOXES and boxes[-1] == result.bbox
    blank = chain.run(np.zeros(SHAPE, np.uint8), spacing_mm=(0.5, 0.5), frame_index=VESSEL_BOXES + 3,
                      previous=result.track)
    assert blank.mask is None and blank.track.vessel_boxes == boxes


@pytest.mark.parametrize("overrides, frames", [
    ({}, VESSEL_BOXES),
    ({"mask.window_px": 0}, 0),
    ({"mask.window_px": 0, "tracking.enabled": True}, 2),
    ({"tracking.enabled": True}, VESSEL_BOXES),
])
def test_prior_frames_covers_the_window(overrides, frames):
    p = params().replace(overrides)
    assert prior_frames(p) == frames


def test_the_window_is_a_speed_setting_the_tuner_leaves_alone():
    from utmr.pipeline.schema import search_space

    assert "mask.window_px" not in {d.path for d in search_space()}


def test_kcl_preset_window_matches_the_whole_frame_on_the_real_series(kcl_series):
    from utmr.pipeline import apply_overrides, load_preset
    from utmr.resources import preset_path
    from utmr.scan import read_scan

    scan = read_scan(kcl_series)
    preset = load_preset(preset_path("kcl"))
    assert preset["mask"]["window_px"] > 0
    runs = []
    for p in (preset, apply_overrides(preset, ["mask.window_px=0"])):
        chain, result, results = Chain(p, cache=False), None, []
        for index in range(scan.n_frames):
            result = chain.run(scan.display(index), spacing_mm=scan.pixel_spacing_mm, frame_index=index,
                               previous=None if result is None else result.track)
            results.append(result)
        runs.append(results)
    assert sum(r.window is not None for r in runs[0]) >= 85
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a.mask, b.mask)
        np.testing.assert_array_equal(a.markers.xy, b.markers.xy)
