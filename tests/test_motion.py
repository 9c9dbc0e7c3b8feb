"""Known answers for the motion stage (utmr.pipeline.motion) and its place in the chain."""

import numpy as np
import pytest

from utmr.compare.scoring import score_run
from utmr.phantom import generate_phantom
from utmr.pipeline import Chain, apply_overrides, detect_scan, load_preset
from utmr.pipeline.markers import Candidates
from utmr.pipeline.motion import MOTION_SOURCE, Motion, background, detect_motion, static_markers
from utmr.pipeline.params import Params, PresetError
from utmr.resources import preset_path

SHAPE = (60, 80)
LEVEL, WALL = 200.0, 20.0
BUBBLE = (30.0, 30.0)  # a dark spot that stays put: not a marker


def _lumen():
    """The lumen: columns 20..59 (x), rows 4..55; dark wall around it."""
    lumen = np.zeros(SHAPE, bool)
    lumen[4:56, 20:60] = True
    return lumen


def _frame(voids, *, seed, depth=120.0, noise=3.0):
    """The lumen at LEVEL on a dark wall, the bubble, Gaussian voids (sigma 1 px) of ``depth``
    at ``voids`` [x, y] and noise; uint8."""
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    image = np.where(_lumen(), LEVEL, WALL)
    for x, y in [BUBBLE, *voids]:
        image = image - depth * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / 2.0)
    image = image + np.random.default_rng(seed).normal(0.0, noise, SHAPE)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _moving(n, step=(0.0, 4.0), start=(45.3, 8.6)):
    """Frames 0..n-1 of one void sliding by ``step`` px per frame, and its positions."""
    xy = np.array(start) + np.arange(n)[:, None] * np.array(step)
    return [_frame([p], seed=i) for i, p in enumerate(xy)], xy


def test_background_is_the_brightest_value_at_each_pixel():
    a = np.array([[1, 9], [5, 2]], np.uint8)
    b = np.array([[4, 3], [5, 7]], np.uint8)
    assert np.array_equal(background([a, b]), [[4, 9], [5, 7]])
    assert background([a]) is not a and np.array_equal(background([a]), a)
    with pytest.raises(ValueError):
        background([])


def test_a_moving_void_is_found_and_a_still_one_is_not():
    frames, xy = _moving(6)
    found = detect_motion(frames[-1], frames[:-1], threshold=8.0, mask=_lumen()).candidates
    assert len(found) == 1 and found.source[0] == MOTION_SOURCE
    assert np.hypot(*(found.xy[0] - xy[-1])) < 0.3  # the bubble, in every frame, gives nothing
    assert found.score[0] == pytest.approx(60.0 / 200.0, abs=0.02)  # the blur halves the 120 deep void
    assert 2.0 < found.size_px[0] < 5.0
    assert len(detect_motion(frames[-1], [frames[-1]], threshold=8.0, mask=_lumen()).candidates) == 0  # nothing moved


def test_a_void_on_the_wall_is_found_within_the_search_margin():
    wall_xy = np.array([[20.0, 20.0 + 5 * i] for i in range(5)])  # centred on the lumen's first column
    frames = [_frame([p], seed=i) for i, p in enumerate(wall_xy)]
    found = detect_motion(frames[-1], frames[:-1], threshold=8.0, mask=_lumen(), search_margin_px=2).candidates
    assert len(found) == 1 and np.hypot(*(found.xy[0] - wall_xy[-1])) < 0.7
    outside = np.array([[17.0, 20.0 + 5 * i] for i in range(5)])  # 3 px into the wall
    frames = [_frame([p], seed=i) for i, p in enumerate(outside)]
    assert len(detect_motion(frames[-1], frames[:-1], threshold=8.0, mask=_lumen(), search_margin_px=2).candidates) == 0


def test_the_threshold_is_in_noise_units():
    path = np.array([[45.3, 8.6 + 4 * i] for i in range(6)])

    def found(noise, threshold):
        frames = [_frame([p], seed=i, depth=30.0, noise=noise) for i, p in enumerate(path)]
        return len(detect_motion(frames[-1], frames[:-1], threshold=threshold, mask=_lumen()).candidates)

    # 30 deep, 15 after the blur: about 14 sd of the difference with a noise of 3, half that with 6
    assert found(3.0, 10.0) == 1 and found(3.0, 20.0) == 0
    assert found(6.0, 10.0) == 0 and found(6.0, 4.0) == 1


def test_refuses_what_it_cannot_compare():
    frames, _ = _moving(3)
    with pytest.raises(ValueError, match="previous frame"):
        detect_motion(frames[-1], [], threshold=8.0)
    with pytest.raises(ValueError, match="shape"):
        detect_motion(frames[-1], [frames[0][:-1]], threshold=8.0)
    with pytest.raises(ValueError, match="sigma"):
        detect_motion(frames[-1], frames[:-1], threshold=8.0, sigma_px=0.0)


def _motion_params(**stage) -> Params:
    changes = {"motion.enabled": True, "motion.frames": 4, "motion.min_frames": 2, "mask.seed": (55.0, 50.0)}
    changes.update({f"motion.{k}": v for k, v in stage.items()})
    return Params.defaults().replace(changes)


def test_chain_runs_motion_once_enough_previous_frames_came_in_order():
    frames, xy = _moving(7)
    chain = Chain(_motion_params())
    result = None
    for index, frame in enumerate(frames):
        result = chain.run(frame, frame_index=index, previous=None if result is None else result.track)
        kept = min(index + 1, 4)
        assert len(result.track.recent) == kept and len(set(result.track.recent_ids)) == kept
        if index < 2:
            assert result.reasons["motion"] == f"{index} of 2 previous frames"
        else:
            assert "motion" not in result.reasons
            moving = result.blob_candidates.xy[result.blob_candidates.source == MOTION_SOURCE]
            assert len(moving) == 1 and np.hypot(*(moving[0] - xy[index])) < 0.3
    assert np.array_equal(result.track.recent[-1], frames[-1]) and not result.track.recent[-1].flags.writeable
    again = chain.run(frames[-1], frame_index=6, previous=result.track)  # frame 6 after itself: no prior
    assert again.reasons["motion"] == "0 of 2 previous frames"


def test_chain_reuses_motion_for_the_same_previous_frames_only():
    frames, _ = _moving(4)
    chain = Chain(_motion_params())
    result = None
    for index, frame in enumerate(frames[:3]):
        result = chain.run(frame, frame_index=index, previous=None if result is None else result.track)
    first = chain.run(frames[3], frame_index=3, previous=result.track)
    same = chain.run(frames[3], frame_index=3, previous=result.track)
    assert "motion" in same.cached
    other = result.track.with_frame(frames[0], 4)
    other = type(other)(2, other.markers, other.age, other.coast, other.still_xy, other.recent, other.recent_ids)
    rerun = chain.run(frames[3], frame_index=3, previous=other)
    assert "motion" not in rerun.cached and "blobs" in rerun.cached
    assert len(first.track.recent) == 4


def test_motion_switched_off_keeps_no_frames():
    frames, _ = _moving(2)
    chain = Chain(Params.defaults().replace({"mask.seed": (55.0, 50.0)}))
    first = chain.run(frames[0], frame_index=0)
    second = chain.run(frames[1], frame_index=1, previous=first.track)
    assert second.reasons["motion"] == "switched off" and second.track.recent == ()


def test_motion_stage_finds_more_markers_on_the_phantom():
    phantom = generate_phantom("good_contrast", seed=0)
    truth, scan = phantom.truth_points(), phantom.to_scan()
    preset = load_preset(preset_path("phantom"))
    on = score_run(truth, detect_scan(scan, preset), cutoff_mm=5.0).totals
    off = score_run(truth, detect_scan(scan, apply_overrides(preset, ["motion.enabled=false"])), cutoff_mm=5.0).totals
    assert on.recall >= off.recall + 0.01  # measured: 0.940 -> 0.963, voids on the wall
    assert on.precision >= off.precision + 0.01  # measured: 0.948 -> 0.963, spots staying put dropped


def test_the_background_level_at_the_peaks_is_the_blurred_background():
    import cv2

    from utmr.pipeline.motion import _blurred_at

    image = (np.random.default_rng(1).random((50, 40)) * 255).astype(np.uint8)
    ys, xs = np.array([0, 3, 25, 49]), np.array([0, 39, 20, 5])  # corners and edges: the border replicated
    for sigma in (0.5, 1.0, 1.7):
        full = cv2.GaussianBlur(image.astype(np.float32), (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        assert _blurred_at(image, ys, xs, sigma) == pytest.approx(full[ys, xs], abs=1e-3)


def test_static_markers_only_while_most_markers_moved():
    assert list(static_markers(np.array([12.0, 15.0, 1.0]), below=3.0, moved=10.0)) == [False, False, True]
    assert not static_markers(np.array([12.0, 1.0, 1.0]), below=3.0, moved=10.0).any()  # one moved: no proof
    assert not static_markers(np.array([12.0, 15.0, 1.0, 2.0, 0.5]), below=3.0, moved=10.0).any()  # most still
    assert list(static_markers(np.array([12.0, 15.0, np.nan, 1.0]), below=3.0, moved=10.0)) == [False, False,
                                                                                                 False, True]
    assert static_markers(np.zeros(0), below=3.0, moved=10.0).shape == (0,)


def test_motion_map_is_read_at_points_within_a_pixel():
    darkening = np.zeros((5, 6), np.float32)
    darkening[2, 3] = 7.0
    found = Motion(Candidates.empty(), darkening, (10, 20))  # the map starts at x 10, y 20
    values = found.at(np.array([[13.0, 22.0], [14.4, 23.4], [11.0, 20.0], [30.0, 30.0]]))
    assert values[:3] == pytest.approx([7.0, 7.0, 0.0]) and np.isnan(values[3])
    assert np.isnan(Motion(found.candidates).at(np.array([[13.0, 22.0]]))[0])  # no map


def test_chain_drops_a_spot_staying_put_while_the_wire_moves():
    path = np.array([[40.0, 8.0], [48.0, 14.0]]) + np.arange(6)[:, None, None] * np.array([0.0, 4.0])
    frames = [_frame(p, seed=i) for i, p in enumerate(path)]  # two voids moving down, the bubble still
    runs = {}
    for below in (0.0, 3.0):
        chain, result = Chain(_motion_params(static_below=below)), None
        for index, frame in enumerate(frames):
            result = chain.run(frame, frame_index=index, previous=None if result is None else result.track)
        runs[below] = result.markers.xy
    bubble = np.array(BUBBLE)
    assert np.hypot(*(runs[0.0] - bubble).T).min() < 1.0  # the bubble passes the detectors
    assert np.hypot(*(runs[3.0] - bubble).T).min() > 5.0  # and is dropped as staying put
    for moving in path[-1]:
        assert np.hypot(*(runs[3.0] - moving).T).min() < 1.0


def test_tracking_does_not_put_back_a_spot_the_motion_stage_sees_staying_put():
    path = np.array([[40.0, 8.0], [48.0, 14.0]]) + np.arange(6)[:, None, None] * np.array([0.0, 4.0])
    frames = [_frame(p, seed=i) for i, p in enumerate(path)]
    params = _motion_params(static_below=3.0).replace({"tracking.enabled": True, "tracking.min_age": 1,
                                                        "tracking.min_peak": 0.0, "tracking.min_mean": 0.0})
    chain, result = Chain(params), None
    for index, frame in enumerate(frames):
        result = chain.run(frame, frame_index=index, previous=None if result is None else result.track)
        if index >= 2:  # the motion stage runs from here; the bubble was a marker before
            assert np.hypot(*(result.markers.xy - np.array(BUBBLE)).T).min() > 5.0, index


def test_nearly_noise_free_frames_do_not_turn_small_changes_into_peaks():
    path = np.array([[45.3, 8.6 + 4 * i] for i in range(6)])
    frames = [_frame([p], seed=i, noise=0.2) for i, p in enumerate(path)]
    found = detect_motion(frames[-1], frames[:-1], threshold=8.0, mask=_lumen()).candidates
    assert len(found) == 1 and np.hypot(*(found.xy[0] - path[-1])) < 0.3


def test_static_below_may_not_exceed_the_threshold():
    with pytest.raises(PresetError, match="static_below 9 must not exceed threshold 8"):
        Params.defaults().replace({"motion.threshold": 8.0, "motion.static_below": 9.0})
