"""Known answers for the tracking stage (utmr.pipeline.tracking) and its place in the chain."""

import numpy as np
import pytest

from utmr.compare.scoring import score_run
from utmr.phantom import generate_phantom
from utmr.pipeline import Chain, apply_overrides, detect_scan, load_preset
from utmr.pipeline.grouping import Markers
from utmr.pipeline.params import Params
from utmr.pipeline.subpixel import NOISE_FLOOR, detrended_centroid
from utmr.pipeline.tracking import (MAX_SIGHTINGS, Track, static_voids, still_sightings, track_markers,
                                    wire_shift)
from utmr.resources import preset_path

SHAPE = (60, 80)
LEVEL, NOISE = 200.0, 3.0
STRONG = np.array([[20.0, 15.0], [30.0, 25.0], [42.0, 33.0]])  # [x, y] px
FAINT = np.array([52.3, 41.6])


def _markers(xy, score=None, size=None) -> Markers:
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = len(xy)
    return Markers(xy=xy, score=np.full(n, 0.5) if score is None else np.asarray(score, float),
                   count=np.ones(n, int), size_px=np.full(n, 3.0) if size is None else np.asarray(size, float))


def _track(xy, *, age=2, coast=0, still=(), frame=0, score=None, size=None) -> Track:
    m = _markers(xy, score, size)
    return Track(frame, m, np.full(len(m), age), np.full(len(m), coast), np.asarray(still, float).reshape(-1, 2))


def _frame(voids, depths, *, noise=NOISE, seed=0):
    """A bright lumen (the whole frame but a 5 px dark border) with Gaussian voids of the given
    depths (gray levels) and noise; returns the image (float) and the lumen."""
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    image = np.full(SHAPE, LEVEL)
    for (x, y), depth in zip(voids, depths):
        image -= depth * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 0.8**2))
    image += np.random.default_rng(seed).normal(0.0, noise, SHAPE)
    lumen = np.zeros(SHAPE, bool)
    lumen[5:-5, 5:-5] = True
    return image, lumen


def test_wire_shift_is_the_median_displacement_of_the_paired_markers():
    before = np.array([[10.0, 10.0], [20.0, 14.0], [30.0, 20.0], [40.0, 30.0]])
    after = before[:3] + [1.5, -2.0]
    after = np.vstack([after, [[70.0, 70.0]], before[3:] + [1.0, -2.0]])  # one new, one a little off
    assert wire_shift(before, after, match_px=4.0) == pytest.approx([1.5, -2.0])
    assert wire_shift(before[:1], after[:1], match_px=4.0) == pytest.approx([0.0, 0.0])  # one pair: no shift
    assert wire_shift(before, after + 50.0, match_px=4.0) == pytest.approx([0.0, 0.0])  # nothing paired


def test_still_sightings_need_others_moving():
    before = np.array([[10.0, 10.0], [20.0, 14.0], [30.0, 20.0], [50.0, 40.0]])
    after = before + [[2.0, 0.0], [2.0, 0.5], [2.1, 0.0], [0.2, 0.1]]  # the last stays put
    seen = still_sightings(before, after, match_px=4.0, still_px=0.7, moved_px=1.5)
    assert seen == pytest.approx(after[3:])
    held = before + [[0.1, 0.0], [0.0, 0.2], [2.0, 0.0], [0.2, 0.1]]  # only one moved: the wire held
    assert len(still_sightings(before, held, match_px=4.0, still_px=0.7, moved_px=1.5)) == 0


def test_static_voids_are_spots_sighted_often_enough():
    still = np.array([[10.0, 10.0], [10.4, 10.2], [30.0, 30.0]])
    assert static_voids(still, reach_px=1.5, confirm=2) == pytest.approx(still[:2])
    assert static_voids(still, reach_px=1.5, confirm=1) == pytest.approx(still)
    assert len(static_voids(still, reach_px=1.5, confirm=0)) == 0
    assert len(static_voids(still, reach_px=0.2, confirm=2)) == 0


def test_a_faint_marker_missing_now_is_recovered_where_the_wire_took_it():
    image, lumen = _frame(np.vstack([STRONG, FAINT]), [80, 80, 80, 4 * NOISE * 2.5])
    shift = np.array([1.0, -0.5])
    previous = _track(np.vstack([STRONG, FAINT]) - shift, score=[0.9, 0.8, 0.7, 0.6], size=[3, 3, 3, 4.5])
    out = track_markers(image, _markers(STRONG), previous, lumen=lumen, radius_px=1.5)
    assert len(out.markers) == 4 and out.dropped == 0
    new = np.flatnonzero(out.coast == 1)
    assert len(new) == 1 and out.markers.count[new[0]] == 0
    assert np.hypot(*(out.markers.xy[new[0]] - FAINT)) < 0.5
    assert out.markers.score[new[0]] == 0.6 and out.markers.size_px[new[0]] == 4.5  # the previous marker's
    assert out.age[new[0]] == 2  # a recovered marker does not age
    assert list(out.age[out.coast == 0]) == [3, 3, 3]  # followed detections do
    assert np.all(np.diff(out.markers.xy[:, 1]) >= 0)  # sorted by y, as Markers are


def test_no_recovery_without_a_void_or_with_a_young_or_coasting_track():
    image, lumen = _frame(STRONG, [80, 80, 80])  # the fourth marker has left: no void there
    previous = _track(np.vstack([STRONG, FAINT]))
    assert len(track_markers(image, _markers(STRONG), previous, lumen=lumen).markers) == 3
    image, lumen = _frame(np.vstack([STRONG, FAINT]), [80, 80, 80, 30])
    young = _track(np.vstack([STRONG, FAINT]), age=1)
    assert len(track_markers(image, _markers(STRONG), young, lumen=lumen, min_age=2).markers) == 3
    coasting = _track(np.vstack([STRONG, FAINT]), coast=3)
    assert len(track_markers(image, _markers(STRONG), coasting, lumen=lumen, max_coast=3).markers) == 3
    assert len(track_markers(image, _markers(STRONG), coasting, lumen=lumen, max_coast=4).markers) == 4
    outside = lumen.copy()
    outside[35:50, 45:60] = False  # the void now lies outside the vessel
    assert len(track_markers(image, _markers(STRONG), previous, lumen=outside).markers) == 3


def test_two_previous_markers_on_one_void_give_one_recovered_marker():
    image, lumen = _frame(np.vstack([STRONG, FAINT]), [80, 80, 80, 30])
    previous = _track(np.vstack([STRONG, FAINT, FAINT + [0.8, 0.0]]))
    out = track_markers(image, _markers(STRONG), previous, lumen=lumen)
    assert int((out.coast > 0).sum()) == 1


def test_detections_on_a_confirmed_static_void_are_dropped():
    image, lumen = _frame(STRONG, [80, 80, 80])
    bubble = STRONG[1]
    previous = _track(STRONG, still=[bubble, bubble + [0.3, 0.0]])
    out = track_markers(image, _markers(STRONG), previous, lumen=lumen)
    assert out.dropped == 1 and len(out.markers) == 2
    assert np.min(np.hypot(*(out.markers.xy - bubble).T)) > 5
    once = _track(STRONG, still=[bubble])
    assert track_markers(image, _markers(STRONG), once, lumen=lumen).dropped == 0
    assert track_markers(image, _markers(STRONG), previous, lumen=lumen, static_confirm=0).dropped == 0


def test_after_a_frame_without_markers_only_the_static_voids_apply():
    image, lumen = _frame(STRONG, [80, 80, 80])
    bubble = STRONG[1]
    empty = _track(np.zeros((0, 2)), still=[bubble, bubble + [0.3, 0.0]])
    out = track_markers(image, _markers(STRONG), empty, lumen=lumen)
    assert out.dropped == 1 and len(out.markers) == 2 and len(out.static_xy) == 2
    np.testing.assert_array_equal(out.age, [1, 1])
    np.testing.assert_array_equal(out.coast, [0, 0])
    np.testing.assert_array_equal(out.still_xy, empty.still_xy)
    nothing = track_markers(image, _markers(np.zeros((0, 2))), empty, lumen=lumen)
    assert len(nothing.markers) == 0 and nothing.dropped == 0


def test_a_spot_staying_put_while_the_wire_moves_becomes_static():
    image, lumen = _frame(STRONG, [80, 80, 80])
    before = STRONG - [[2.0, 0.0], [2.0, 0.0], [0.0, 0.0]]  # the third stayed put, the others moved 2 px
    track = _track(before)
    for _ in range(2):
        out = track_markers(image, _markers(STRONG), track, lumen=lumen)
        track = Track(1, out.markers, out.age, out.coast, out.still_xy)
    assert len(out.still_xy) == 1 and out.still_xy[0] == pytest.approx(STRONG[2])
    moved = track_markers(image, _markers(STRONG), _track(before, still=[STRONG[2]]), lumen=lumen)
    assert moved.dropped == 1 and len(moved.static_xy) == 2


def test_sightings_are_capped():
    still = np.tile([[30.0, 30.0]], (MAX_SIGHTINGS + 50, 1))
    image, lumen = _frame(STRONG, [80, 80, 80])
    before = STRONG - [[2.0, 0.0], [2.0, 0.0], [0.0, 0.0]]
    out = track_markers(image, _markers(STRONG), _track(before, still=still), lumen=lumen)
    assert len(out.still_xy) == MAX_SIGHTINGS


def test_without_a_previous_track_or_lumen_the_markers_pass_through():
    image, lumen = _frame(STRONG, [80, 80, 80])
    for previous, mask in ((None, lumen), (_track(np.vstack([STRONG, FAINT])), None)):
        out = track_markers(image, _markers(STRONG), previous, lumen=mask)
        assert out.markers.xy == pytest.approx(STRONG) and not out.coast.any() and out.dropped == 0
    blank, _ = _frame([], [])
    assert len(track_markers(blank, Markers.empty(), _track(STRONG), lumen=lumen).markers) == 0  # no voids
    missed = track_markers(image, Markers.empty(), _track(STRONG), lumen=lumen)  # the detectors found none
    assert missed.markers.xy == pytest.approx(STRONG, abs=0.3) and list(missed.coast) == [1, 1, 1]


def test_placement_contrast_in_noise_units():
    image, lumen = _frame([], [], noise=0.0)
    image[40, 50] -= 60.0  # a one-pixel void on a flat lumen: no residuals, the noise is the floor
    flat = detrended_centroid(image, [[50.0, 40.0]], lumen=lumen, radius_px=1.5, contrast=True)
    assert flat.xy[0] == pytest.approx([50.0, 40.0])
    assert flat.peak_contrast[0] == pytest.approx(60.0 / NOISE_FLOOR)
    assert flat.mean_contrast[0] == pytest.approx(60.0 / 13 / NOISE_FLOOR)  # 13 pixels within 2 px
    noisy, _ = _frame([FAINT], [60.0], noise=6.0, seed=3)
    placed = detrended_centroid(noisy, FAINT[None], lumen=lumen, radius_px=1.5, contrast=True)
    assert 7.0 < placed.peak_contrast[0] < 13.0  # about 60 / 6
    assert 0.3 * placed.peak_contrast[0] < placed.mean_contrast[0] < placed.peak_contrast[0]
    nothing = detrended_centroid(noisy, [[30.0, 45.0]], lumen=lumen, radius_px=1.5, contrast=True)
    assert nothing.mean_contrast[0] < 1.5
    border = detrended_centroid(noisy, [[1.0, 1.0]], lumen=lumen, radius_px=1.5, contrast=True)
    assert detrended_centroid(noisy, FAINT[None], lumen=lumen).peak_contrast is None  # only when asked
    assert np.isnan(border.peak_contrast[0]) and np.isnan(border.mean_contrast[0])  # no lumen there
    assert np.isnan(border.peak_depth[0])


def test_placement_depth_is_a_fraction_of_the_lumens_level():
    image, lumen = _frame([], [], noise=0.0)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    image += 0.5 * (xx - 50.0) + 0.25 * (yy - 30.0)  # a sloping lumen: at the void LEVEL + 5 + 2.5
    image[40, 60] -= 60.0
    placed = detrended_centroid(image, [[60.0, 40.0]], lumen=lumen, radius_px=1.5, contrast=True)
    assert placed.peak_depth[0] == pytest.approx(60.0 / (LEVEL + 7.5))
    dark = detrended_centroid(image - LEVEL - 100.0, [[60.0, 40.0]], lumen=lumen, radius_px=1.5, contrast=True)
    assert np.isnan(dark.peak_depth[0])  # the plane lies below zero there: no level to divide by


def test_recovery_needs_a_void_deep_enough_for_its_lumen():
    depth = 0.15 * LEVEL  # 15 % of the lumen's level, 10 noise sd
    image, lumen = _frame(np.vstack([STRONG, FAINT]), [80, 80, 80, depth])
    previous = _track(np.vstack([STRONG, FAINT]))
    for min_depth, expected in ((0.0, 4), (0.08, 4), (0.25, 3)):
        out = track_markers(image, _markers(STRONG), previous, lumen=lumen, min_peak=0.0, min_mean=0.0,
                            min_depth=min_depth)
        assert len(out.markers) == expected, min_depth


def _tracking_chain_frames():
    phantom = generate_phantom("low_contrast", seed=1, n_frames=8)
    scan = phantom.to_scan()
    params = apply_overrides(load_preset(preset_path("phantom")), ["tracking.enabled=true"])
    return scan, params


def test_chain_takes_the_previous_track_only_for_the_next_frame():
    scan, params = _tracking_chain_frames()
    chain = Chain(params)
    first = chain.run(scan.display(0), spacing_mm=scan.pixel_spacing_mm, frame_index=0)
    assert first.reasons["tracking"] == "no previous frame"
    assert first.track is not None and first.track.frame_index == 0
    assert len(first.track.markers) == len(first.detected_xy)
    skipped = chain.run(scan.display(2), spacing_mm=scan.pixel_spacing_mm, frame_index=2, previous=first.track)
    assert skipped.reasons["tracking"] == "no previous frame"
    second = chain.run(scan.display(1), spacing_mm=scan.pixel_spacing_mm, frame_index=1, previous=first.track)
    assert "tracking" not in second.reasons
    again = chain.run(scan.display(1), spacing_mm=scan.pixel_spacing_mm, frame_index=1, previous=first.track)
    assert "tracking" in again.cached
    other = Track(0, first.track.markers.subset(np.arange(len(first.track.markers)) > 0), first.track.age[1:],
                  first.track.coast[1:], first.track.still_xy, first.track.recent, first.track.recent_ids)
    changed = chain.run(scan.display(1), spacing_mm=scan.pixel_spacing_mm, frame_index=1, previous=other)
    assert "tracking" not in changed.cached and "grouping" in changed.cached


def test_tracking_switched_off_passes_the_markers_through():
    scan, params = _tracking_chain_frames()
    off = Params.defaults()
    result = Chain(off).run(scan.display(0), spacing_mm=scan.pixel_spacing_mm, frame_index=0)
    assert result.reasons["tracking"] == "switched off" and not result.recovered.any()


def test_tracking_finds_more_markers_on_the_phantom():
    phantom = generate_phantom("low_contrast", seed=1)
    truth, scan = phantom.truth_points(), phantom.to_scan()
    preset = load_preset(preset_path("phantom"))
    on = score_run(truth, detect_scan(scan, preset), cutoff_mm=5.0).totals
    off = score_run(truth, detect_scan(scan, apply_overrides(preset, ["tracking.enabled=false"])),
                    cutoff_mm=5.0).totals
    assert on.recall >= off.recall + 0.03  # measured: 0.911 -> 0.965
    assert on.precision >= off.precision - 0.03


def test_recovered_markers_are_drawn_apart():
    from utmr.pipeline.result import MARKER_COLOR, RECOVERED_COLOR, draw_markers

    image = np.full((20, 30), 100, np.uint8)
    rgb = draw_markers(image, np.array([[5.0, 10.0], [20.0, 10.0]]), recovered=np.array([False, True]))

    def near(pixel, color):
        return np.abs(pixel.astype(int) - color).max() <= 3

    assert near(rgb[10, 5], MARKER_COLOR) and near(rgb[7, 8], (100, 100, 100))  # an upright cross
    assert near(rgb[10, 20], RECOVERED_COLOR) and near(rgb[8, 18], RECOVERED_COLOR)  # a diagonal one
    assert near(rgb[10, 23], (100, 100, 100))


def test_a_tip_flexing_while_the_shaft_holds_still_is_not_the_wire_moving():
    shaft = np.array([[20.0, 10.0], [20.0, 20.0], [20.0, 30.0], [20.0, 40.0]])
    tip_before, tip_after = np.array([[30.0, 48.0], [38.0, 50.0]]), np.array([[32.0, 48.0], [40.0, 50.0]])
    before, after = np.vstack([shaft, tip_before]), np.vstack([shaft, tip_after])
    assert len(still_sightings(before, after, match_px=4.0, still_px=0.7, moved_px=1.5)) == 0
    pushed = np.vstack([shaft[:1], shaft[1:] + [0.0, 2.0], tip_after])  # most markers moved: one stayed
    assert still_sightings(before, pushed, match_px=4.0, still_px=0.7, moved_px=1.5) == pytest.approx(shaft[:1])


def test_the_tracks_key_covers_what_recovery_copies():
    a = _track(STRONG, size=[3, 3, 3])
    b = _track(STRONG, size=[3, 3, 9])
    assert a.key != b.key and a.key == _track(STRONG, size=[3, 3, 3]).key


def test_detections_file_flags_recovered_points():
    scan, params = _tracking_chain_frames()
    frames = detect_scan(scan, params).frames
    assert all(len(f.extra["recovered"]) == len(f.points) for f in frames)
    assert not any(frames[0].extra["recovered"]) and any(any(f.extra["recovered"]) for f in frames[1:])
