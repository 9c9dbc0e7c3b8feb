"""Tests for utmr.compare.scoring: whole runs built in memory with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from utmr.compare import score_frame, score_run
from utmr.points import FramePoints, PointsFile, PointsFileError

SPACING = (0.5, 1.0)  # row 0.5 mm, col 1.0 mm


def points_file(kind, frames, *, spacing=SPACING, size=(64, 48), unlabelled=()):
    return PointsFile(
        kind=kind,
        scan="test",
        image_size=size,
        pixel_spacing_mm=spacing,
        frames=[
            FramePoints(
                frame=i,
                source=f"IM_{i}",
                points=np.array(p, dtype=float).reshape(-1, 2),
                status="unlabelled" if i in unlabelled else None,
            )
            for i, p in enumerate(frames)
        ],
    )


TRUTH = [
    [[10.0, 10.0], [30.0, 10.0]],  # frame 0
    [[10.0, 20.0]],  # frame 1
    [],  # frame 2: nothing there
    [[40.0, 40.0]],  # frame 3: unlabelled, skipped
    [[5.0, 5.0], [50.0, 5.0]],  # frame 4
]
DETECTIONS = [
    [[11.0, 10.0], [30.0, 14.0], [60.0, 40.0]],  # 2 correct (1 mm, 2 mm), 1 incorrect
    [],  # missed, no detection at all
    [[20.0, 20.0]],  # 1 incorrect
    [[0.0, 0.0]],  # ignored: truth frame unlabelled
    [[5.0, 5.0], [50.0, 30.0]],  # 1 correct (0 mm), 1 missed, 1 incorrect (12.5 mm away)
]


@pytest.fixture
def run():
    return score_run(
        points_file("truth", TRUTH, unlabelled={3}),
        points_file("detections", DETECTIONS),
        truth_name="truth.json",
        detections_name="det.json",
    )


def test_totals(run):
    t = run.totals
    assert run.skipped_frames == (3,) and t.n_skipped == 1 and t.n_frames == 4
    assert (t.n_truth, t.n_detections, t.n_correct, t.n_missed, t.n_incorrect) == (5, 6, 3, 2, 3)
    assert t.recall == pytest.approx(3 / 5)
    assert t.precision == pytest.approx(3 / 6)
    assert t.f1 == pytest.approx(2 * 3 / (5 + 6))
    assert t.incorrect_per_frame == pytest.approx(3 / 4)
    assert t.frames_without_detection == (1,)
    assert run.label == "det.json" and run.method == "optimal" and run.cutoff_mm == 5.0


def test_per_frame(run):
    table = run.per_frame
    assert table.frame.tolist() == [0, 1, 2, 4]
    assert table.source == ("IM_0", "IM_1", "IM_2", "IM_4")
    assert table.n_truth.tolist() == [2, 1, 0, 2]
    assert table.n_detections.tolist() == [3, 0, 1, 2]
    assert table.n_correct.tolist() == [2, 0, 0, 1]
    assert table.n_missed.tolist() == [0, 1, 0, 1]
    assert table.n_incorrect.tolist() == [1, 0, 1, 1]
    np.testing.assert_allclose(table.mean_error_mm, [1.5, np.nan, np.nan, 0.0])
    np.testing.assert_allclose(table.recall, [1.0, 0.0, np.nan, 0.5])
    np.testing.assert_allclose(table.precision, [2 / 3, np.nan, 0.0, 0.5])


def test_pairs_and_error(run):
    # Frame 0: (+1 px x) = +1 mm dx; (+4 px y) = +2 mm dy. Frame 4: exact.
    assert run.pairs.frame.tolist() == [0, 0, 4]
    np.testing.assert_allclose(run.pairs.dx_mm, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(run.pairs.dy_mm, [0.0, 2.0, 0.0])
    np.testing.assert_allclose(run.pairs.error_mm, [1.0, 2.0, 0.0])
    assert run.error.n == 3 and run.error.mean_mm == pytest.approx(1.0)
    assert run.error.bias_dx_mm == pytest.approx(1 / 3) and run.error.bias_dy_mm == pytest.approx(2 / 3)
    assert run.normality.ran


def test_cutoff_and_method_are_used():
    truth = points_file("truth", TRUTH, unlabelled={3})
    detections = points_file("detections", DETECTIONS)
    tight = score_run(truth, detections, cutoff_mm=1.5)
    assert tight.totals.n_correct == 2 and tight.cutoff_mm == 1.5
    wide = score_run(truth, detections, cutoff_mm=13.0)
    assert wide.totals.n_correct == 4  # frame 4's 12.5 mm pair now counts
    greedy = score_run(truth, detections, method="greedy", label="thesis")
    assert greedy.method == "greedy" and greedy.label == "thesis"
    with pytest.raises(ValueError, match="method"):
        score_run(truth, detections, method="best")


def test_detections_as_arrays_give_the_same_score(run):
    truth = points_file("truth", TRUTH, unlabelled={3})
    arrays = [np.array(p, dtype=float).reshape(-1, 2) for p in DETECTIONS]
    from_arrays = score_run(truth, arrays, truth_name="truth.json", detections_name="det.json")
    assert from_arrays.totals == run.totals
    np.testing.assert_array_equal(from_arrays.pairs.error_mm, run.pairs.error_mm)
    with pytest.raises(PointsFileError, match="search: 4 frames vs 5 in truth"):
        score_run(truth, arrays[:4], detections_name="search")
    arrays[2] = np.array([1.0, 2.0, 3.0])
    with pytest.raises(PointsFileError, match="search: frame 2"):
        score_run(truth, arrays, detections_name="search")


def test_known_shift_over_a_run():
    rng = np.random.default_rng(3)
    frames = [np.stack([rng.uniform(0, 5, 4) + 12.0 * np.arange(4), rng.uniform(0, 40, 4)], 1) for _ in range(6)]
    truth = points_file("truth", frames)
    shifted = points_file("detections", [f + [1.5, -2.0] for f in frames])
    score = score_run(truth, shifted)
    assert score.totals.recall == 1.0 and score.totals.precision == 1.0
    np.testing.assert_allclose(score.pairs.error_mm, math.hypot(1.5, 1.0))
    assert score.error.bias_dx_mm == pytest.approx(1.5) and score.error.bias_dy_mm == pytest.approx(-1.0)
    assert score.error.sd_mm == pytest.approx(0.0, abs=1e-12)
    assert not score.normality.ran and score.normality.skipped == "all errors are equal"


@pytest.mark.parametrize(
    "change, message",
    [
        ({"spacing": (0.5, 0.9)}, r"det\.json: does not match the truth: pixel_spacing_mm \[0\.5, 0\.9\] vs \[0\.5, 1\.0\] in truth\.json"),
        ({"size": (48, 64)}, r"det\.json: does not match the truth: image_size \[48, 64\] vs \[64, 48\] in truth\.json"),
        ({"n_frames": 4}, r"det\.json: does not match the truth: 4 frames vs 5 in truth\.json"),
    ],
)
def test_refuses_files_that_disagree(change, message):
    truth = points_file("truth", TRUTH)
    frames = DETECTIONS[: change.get("n_frames", len(DETECTIONS))]
    detections = points_file(
        "detections", frames, spacing=change.get("spacing", SPACING), size=change.get("size", (64, 48))
    )
    with pytest.raises(PointsFileError, match=message):
        score_run(truth, detections, truth_name="truth.json", detections_name="det.json")


def test_refuses_detections_as_truth():
    with pytest.raises(PointsFileError, match=r"det\.json: kind is 'detections'; the first file must be the truth"):
        score_run(points_file("detections", DETECTIONS), points_file("detections", DETECTIONS), truth_name="det.json")


def test_second_truth_file_as_detections_skips_its_unlabelled_frames():
    a = points_file("truth", TRUTH, unlabelled={3})
    b = points_file("truth", TRUTH, unlabelled={0})
    score = score_run(a, b)
    assert score.skipped_frames == (0, 3)
    assert score.totals.recall == 1.0 and score.totals.n_truth == 3


def test_all_frames_unlabelled():
    score = score_run(points_file("truth", TRUTH, unlabelled=set(range(5))), points_file("detections", DETECTIONS))
    assert score.totals.n_frames == 0 and score.totals.n_skipped == 5
    assert math.isnan(score.totals.recall) and math.isnan(score.error.mean_mm)
    assert score.pairs.error_mm.shape == (0,) and not score.normality.ran


def test_score_frame_for_live_use():
    s = score_frame([[10.0, 10.0], [30.0, 10.0]], [[11.0, 10.0]], spacing_mm=SPACING, frame=7)
    assert s.frame == 7
    assert (s.n_truth, s.n_detections, s.n_correct, s.n_missed, s.n_incorrect) == (2, 1, 1, 1, 0)
    assert s.recall == 0.5 and s.precision == 1.0 and s.f1 == pytest.approx(2 / 3)
    assert s.mean_error_mm == 1.0
    empty = score_frame(np.zeros((0, 2)), np.zeros((0, 2)), spacing_mm=SPACING)
    assert empty.frame is None
    assert math.isnan(empty.recall) and math.isnan(empty.precision) and math.isnan(empty.mean_error_mm)
