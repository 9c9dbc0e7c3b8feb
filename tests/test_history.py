"""Known answers for running frames out of order with their prior (utmr.pipeline.history)."""

import pytest

from utmr.phantom import generate_phantom
from utmr.pipeline import Chain, apply_overrides, detect_scan, load_preset
from utmr.pipeline.history import TRACKING_PRIOR_FRAMES, TrackHistory, prior_frames
from utmr.pipeline.params import Params
from utmr.resources import preset_path


def test_prior_frames_follow_the_stages_that_need_a_prior():
    off = Params.defaults()
    assert prior_frames(off) == 0
    assert prior_frames(off.replace({"tracking.enabled": True})) == TRACKING_PRIOR_FRAMES
    assert prior_frames(off.replace({"motion.enabled": True, "motion.frames": 7})) == 7
    assert prior_frames(off.replace({"motion.enabled": True, "motion.frames": 1, "motion.min_frames": 1,
                                     "tracking.enabled": True})) == TRACKING_PRIOR_FRAMES


@pytest.fixture(scope="module")
def phantom():
    scan = generate_phantom("low_contrast", seed=1, n_frames=12).to_scan()
    params = apply_overrides(load_preset(preset_path("phantom")), ["motion.frames=4", "motion.min_frames=2"])
    return scan, params, detect_scan(scan, params)


def _runs(history: TrackHistory) -> int:
    return history.chain.calls["grouping"]


def test_a_jump_runs_the_frames_before_it_and_matches_frames_in_order(phantom):
    scan, params, expected = phantom
    history = TrackHistory(Chain(params, cache=False))
    result = history.run(scan.display, 9, spacing_mm=scan.pixel_spacing_mm)
    assert _runs(history) == 5  # frames 5-8 for the prior (motion.frames = 4), then 9
    assert sorted(history.tracks) == [5, 6, 7, 8, 9]
    assert result.detected_xy == pytest.approx(expected.frames[9].points)
    history.run(scan.display, 10, spacing_mm=scan.pixel_spacing_mm)
    assert _runs(history) == 6  # the next frame has its prior: one run
    history.run(scan.display, 7, spacing_mm=scan.pixel_spacing_mm)
    assert _runs(history) == 7  # so has a frame run before, with its predecessor kept


def test_early_frames_and_no_reach_run_alone(phantom):
    scan, params, expected = phantom
    history = TrackHistory(Chain(params, cache=False))
    history.run(scan.display, 2, spacing_mm=scan.pixel_spacing_mm)
    assert _runs(history) == 3  # frames 0-2: the scan starts there
    alone = history.run(scan.display, 8, spacing_mm=scan.pixel_spacing_mm, reach=0)
    assert _runs(history) == 4 and alone.reasons["tracking"] == "no previous frame"


def test_only_the_latest_tracks_are_kept(phantom):
    scan, params, _ = phantom
    history = TrackHistory(Chain(params, cache=False), max_tracks=3)
    for index in (0, 1, 2, 3):
        history.run(scan.display, index, spacing_mm=scan.pixel_spacing_mm)
    assert list(history.tracks) == [1, 2, 3]
    history.clear()
    assert not history.tracks
    with pytest.raises(ValueError, match="max_tracks"):
        TrackHistory(max_tracks=0)
