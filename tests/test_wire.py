"""Known-answer tests for stage 9 (utmr.pipeline.wire): ordering, tip choice, spline."""

import numpy as np
import pytest

from utmr.pipeline.wire import fit_wire


def s_curve(m=12):
    t = np.linspace(0.0, 1.0, m)
    return np.column_stack([150 + 45 * np.sin(2 * np.pi * t), 30 + 250 * t])


def u_curve(m=15):
    """Down the left arm, round the bend, up the right arm (arms 80 px apart)."""
    arm = np.linspace(0, 100, 5)
    left = np.column_stack([np.full(5, 100.0), 50 + arm])
    theta = np.linspace(np.pi, 0, 7)[1:-1]
    bend = np.column_stack([140 + 40 * np.cos(theta), 150 + 40 * np.sin(theta)])
    right = np.column_stack([np.full(5, 180.0), 150 - arm])
    pts = np.vstack([left, bend, right])
    assert len(pts) == m
    return pts


@pytest.mark.parametrize("curve", [s_curve, u_curve])
def test_shuffled_curve_is_ordered_from_the_big_tip_marker(curve):
    truth = curve()
    m = len(truth)
    size = np.full(m, 3.0)
    size[-1] = 6.0  # the tip is the last point of the curve
    for seed in range(4):
        p = np.random.default_rng(seed).permutation(m)
        wire = fit_wire(truth[p], marker_size=size[p])
        assert wire.tip_rule == "largest"
        assert np.array_equal(wire.markers_xy, truth[::-1])
        assert np.array_equal(truth[p][wire.order], wire.markers_xy)
        assert np.array_equal(wire.tip_xy, truth[-1])


def test_spline_passes_through_markers_with_the_right_sample_count():
    truth = s_curve()
    wire = fit_wire(truth, marker_size=np.r_[6.0, np.full(11, 3.0)], samples_per_gap=10)
    assert wire.spline_xy.shape == (10 * 11 + 1, 2)
    assert np.abs(wire.spline_xy[::10] - truth).max() < 1e-9
    assert np.all(np.diff(wire.arc_length_px) > 0)
    assert wire.arc_length_px[0] == 0.0
    chord = np.hypot(*np.diff(truth, axis=0).T).sum()
    assert chord <= wire.arc_length_px[-1] <= 1.1 * chord


def test_spline_is_smooth_between_markers():
    truth = s_curve()
    wire = fit_wire(truth, samples_per_gap=8)
    step = np.diff(wire.spline_xy, axis=0)
    turn = np.abs(np.angle(np.exp(1j * np.diff(np.arctan2(step[:, 1], step[:, 0])))))
    assert turn.max() < np.radians(15)


def test_two_markers_give_a_straight_line():
    wire = fit_wire([[0.0, 0.0], [10.0, 20.0]], samples_per_gap=4)
    assert wire.spline_xy.shape == (5, 2)
    assert np.allclose(wire.spline_xy, np.linspace([0, 0], [10, 20], 5))


def test_three_markers_use_a_quadratic():
    pts = np.array([[0.0, 0.0], [10.0, 10.0], [20.0, 0.0]])
    wire = fit_wire(pts, marker_score=np.array([1.0, 0.5, 0.2]), samples_per_gap=2)
    assert wire.spline_xy.shape == (5, 2)
    assert wire.tip_rule == "score" and np.array_equal(wire.tip_xy, pts[0])
    mid = wire.spline_xy[1]
    assert mid[1] > 5.0, "a straight polyline would give y = 5 here"


def test_off_path_marker_is_left_out():
    truth = s_curve()
    along = truth[6] - truth[4]
    normal = np.array([along[1], -along[0]]) / np.hypot(*along)
    stray = truth[5] + 10.0 * normal[None, :]
    pts = np.vstack([truth, stray])
    wire = fit_wire(pts, marker_size=np.r_[6.0, np.full(12, 3.0)])
    assert len(wire.markers_xy) == 12
    assert 12 not in wire.order
    assert np.array_equal(wire.markers_xy, truth)


def test_tip_rules_in_order():
    line = np.column_stack([np.full(5, 50.0), np.linspace(10, 90, 5)])
    mask = np.ones((100, 100), bool)
    # the dominant largest marker beats the scores
    w = fit_wire(line, marker_size=[3, 3, 3, 3, 6], marker_score=[1, 0, 0, 0, 0])
    assert w.tip_rule == "largest" and w.tip_xy.tolist() == [50.0, 90.0]
    # largest not dominant (the second largest is close), but the ends differ enough
    w = fit_wire(line, marker_size=[3, 3, 4, 3.9, 4.0], marker_score=[1, 0, 0, 0, 0])
    assert w.tip_rule == "end_size" and w.tip_xy.tolist() == [50.0, 90.0]
    # sizes too similar -> score decides
    w = fit_wire(line, marker_size=[3, 3, 3, 3, 3.3], marker_score=[0.95, 0, 0, 0, 0.5])
    assert w.tip_rule == "score" and w.tip_xy.tolist() == [50.0, 10.0]
    # no size or score -> the end farther from the image border (y = 90 is 9 px from it)
    shifted = line + [0, -5]
    w = fit_wire(shifted, mask=mask)
    assert w.tip_rule == "border" and w.tip_xy.tolist() == [50.0, 85.0]
    # nothing to go on -> the upper end
    w = fit_wire(line[::-1])
    assert w.tip_rule == "upper" and w.tip_xy.tolist() == [50.0, 10.0]


def test_detections_ahead_of_the_big_tip_marker_are_dropped():
    line = np.column_stack([np.full(8, 50.0), np.linspace(10, 150, 8)])
    size = np.array([3, 3, 7, 3, 3, 3, 3, 3.0])  # two small ones beyond the tip marker
    w = fit_wire(line, marker_size=size)
    assert w.tip_rule == "largest"
    assert np.array_equal(w.markers_xy, line[2:])
    assert w.order.tolist() == [2, 3, 4, 5, 6, 7]
    assert w.spline_xy.shape == (10 * 5 + 1, 2)


def test_a_big_marker_deep_inside_the_wire_is_not_cut_at():
    line = np.column_stack([np.full(9, 50.0), np.linspace(10, 170, 9)])
    size = np.array([3, 3, 3, 3, 7, 3, 3, 3, 3.0])
    w = fit_wire(line, marker_size=size, marker_score=np.r_[np.zeros(8), 1.0])
    assert w.tip_rule == "score" and len(w.markers_xy) == 9
    assert w.tip_xy.tolist() == [50.0, 170.0]


def test_duplicates_count_once_and_too_few_markers_raise():
    w = fit_wire([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0]], samples_per_gap=5)
    assert len(w.markers_xy) == 2 and w.spline_xy.shape == (6, 2)
    with pytest.raises(ValueError, match="fewer than 2 markers"):
        fit_wire([[1.0, 2.0]])
    with pytest.raises(ValueError, match="fewer than 2 markers"):
        fit_wire([[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match="fewer than 2 markers"):
        fit_wire(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="degree"):
        fit_wire([[0.0, 0.0], [1.0, 1.0]], degree=0)
    with pytest.raises(ValueError, match="samples_per_gap"):
        fit_wire([[0.0, 0.0], [1.0, 1.0]], samples_per_gap=0)


def test_the_straightest_leaf_ends_the_wire_not_the_farthest():
    # a wire down a slight curve; at its lower end a false marker 50 px off to the side hangs from
    # the same next-to-last marker as the true last one, 20 px further on
    wire = np.array([[100.0, 20.0], [102.0, 45.0], [105.0, 70.0], [109.0, 95.0], [114.0, 120.0]])
    true_last = [119.0, 140.0]
    side = [160.0, 110.0]
    pts = np.vstack([wire, [true_last], [side]])
    size = np.full(len(pts), 3.0)
    size[0] = 6.0
    farthest = fit_wire(pts, marker_size=size)
    assert farthest.order.tolist() == [0, 1, 2, 3, 4, 6]
    straightest = fit_wire(pts, marker_size=size, straightest_ends=True)
    assert straightest.order.tolist() == [0, 1, 2, 3, 4, 5]
    assert fit_wire(wire, marker_size=size[:5], straightest_ends=True).order.tolist() == [0, 1, 2, 3, 4]


def test_straightest_ends_ignore_repeated_markers():
    repeated_last = [[0, 0], [10, 0], [20, 0], [30, 0], [30, 0], [41, 3]]
    repeated_inner = [[0, 0], [10, 0], [20, 0], [20, 0], [22, -9], [30, 0.5]]
    for pts in (repeated_last, repeated_inner):
        assert fit_wire(pts, straightest_ends=True).order.tolist() == fit_wire(pts).order.tolist()
        assert len(fit_wire(pts, straightest_ends=True).markers_xy) == len(pts) - 1 - (pts is repeated_inner)
