"""Tests for utmr.compare.matching: hand-computed cases for both methods and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from utmr.compare.matching import match_frame, offsets_mm

UNIT = (1.0, 1.0)


def pairs(match) -> list[tuple[int, int]]:
    return list(zip(match.truth_index.tolist(), match.detection_index.tolist()))


@pytest.mark.parametrize("method", ["optimal", "greedy"])
def test_simple_frame(method):
    truth = [[0.0, 0.0], [10.0, 0.0]]
    detections = [[10.0, 2.0], [50.0, 50.0], [1.0, 0.0]]
    m = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=5.0, method=method)
    assert pairs(m) == [(0, 2), (1, 0)]
    np.testing.assert_allclose(m.error_mm, [1.0, 2.0])
    np.testing.assert_allclose(m.dx_mm, [1.0, 0.0])
    np.testing.assert_allclose(m.dy_mm, [0.0, 2.0])
    assert m.missed.tolist() == [] and m.incorrect.tolist() == [1]
    assert (m.n_truth, m.n_detections, m.n_correct, m.n_missed, m.n_incorrect) == (2, 3, 2, 0, 1)


@pytest.mark.parametrize("method", ["optimal", "greedy"])
def test_anisotropic_spacing_uses_col_for_x_and_row_for_y(method):
    # spacing (row 2.0 mm, col 0.5 mm): 4 px along x = 2 mm, 3 px along y = 6 mm.
    m = match_frame([[10.0, 10.0]], [[14.0, 10.0]], spacing_mm=(2.0, 0.5), cutoff_mm=5.0, method=method)
    assert m.n_correct == 1
    assert m.dx_mm.tolist() == [2.0] and m.dy_mm.tolist() == [0.0] and m.error_mm.tolist() == [2.0]
    m = match_frame([[10.0, 10.0]], [[10.0, 13.0]], spacing_mm=(2.0, 0.5), cutoff_mm=5.0, method=method)
    assert m.n_correct == 0 and m.missed.tolist() == [0] and m.incorrect.tolist() == [0]
    m = match_frame([[10.0, 10.0]], [[10.0, 12.0]], spacing_mm=(2.0, 0.5), cutoff_mm=5.0, method=method)
    assert m.dy_mm.tolist() == [4.0]


@pytest.mark.parametrize("method", ["optimal", "greedy"])
def test_cutoff_is_inclusive(method):
    m = match_frame([[0.0, 0.0]], [[3.0, 4.0]], spacing_mm=UNIT, cutoff_mm=5.0, method=method)
    assert m.n_correct == 1 and m.error_mm.tolist() == [5.0]
    m = match_frame([[0.0, 0.0]], [[3.0, 4.0]], spacing_mm=UNIT, cutoff_mm=4.999, method=method)
    assert m.n_correct == 0


def test_greedy_and_optimal_differ_in_pairs():
    # Along x: truth A=0, B=2; detections a=1.1, b=3.5. Distances A-a 1.1, B-a 0.9, B-b 1.5,
    # A-b 3.5. Greedy takes B-a (0.9) first and is left with A-b (3.5): total 4.4.
    # The optimal assignment is A-a + B-b: total 2.6.
    truth = [[0.0, 0.0], [2.0, 0.0]]
    detections = [[1.1, 0.0], [3.5, 0.0]]
    greedy = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=5.0, method="greedy")
    optimal = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=5.0, method="optimal")
    assert pairs(greedy) == [(0, 1), (1, 0)]
    np.testing.assert_allclose(greedy.error_mm, [3.5, 0.9])
    assert pairs(optimal) == [(0, 0), (1, 1)]
    np.testing.assert_allclose(optimal.error_mm, [1.1, 1.5])


def test_greedy_and_optimal_differ_in_count():
    # Cutoff 2.5: truth A=0, B=3.5; detections a=1.5 (A 1.5, B 2.0), b=-2.2 (A 2.2, B 5.7).
    # Greedy takes A-a, leaving B without an allowed partner: 1 correct, 1 missed, 1 incorrect.
    # Optimal pairs A-b and B-a: 2 correct.
    truth = [[0.0, 0.0], [3.5, 0.0]]
    detections = [[1.5, 0.0], [-2.2, 0.0]]
    greedy = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=2.5, method="greedy")
    optimal = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=2.5, method="optimal")
    assert pairs(greedy) == [(0, 0)]
    assert greedy.missed.tolist() == [1] and greedy.incorrect.tolist() == [1]
    assert pairs(optimal) == [(0, 1), (1, 0)]
    np.testing.assert_allclose(optimal.error_mm, [2.2, 2.0])


def test_optimal_applies_cutoff_inside_the_assignment():
    # Assigning on raw distances then dropping long pairs would pair A with the far stray c
    # (total 1992 < 2008) and keep only B-a. The cutoff-aware assignment keeps A-a and B-b.
    truth = [[0.0, 0.0], [8.0, 0.0], [1000.0, 0.0]]
    detections = [[4.0, 0.0], [12.0, 0.0], [-1000.0, 0.0]]
    m = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=5.0, method="optimal")
    assert pairs(m) == [(0, 0), (1, 1)]
    assert m.missed.tolist() == [2] and m.incorrect.tolist() == [2]


def test_greedy_ties_are_broken_by_coordinates():
    # All four pairs are 1 mm apart except B-b: ties broken by truth x (A first), then
    # detection x (b at -1 before a at +1), whatever the listing order.
    truth = [[0.0, 0.0], [2.0, 0.0]]
    detections = [[1.0, 0.0], [-1.0, 0.0]]
    m = match_frame(truth, detections, spacing_mm=UNIT, cutoff_mm=5.0, method="greedy")
    assert pairs(m) == [(0, 1), (1, 0)]
    m = match_frame(truth[::-1], detections[::-1], spacing_mm=UNIT, cutoff_mm=5.0, method="greedy")
    assert pairs(m) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("method", ["optimal", "greedy"])
def test_empty_inputs(method):
    m = match_frame([], [], spacing_mm=UNIT, method=method)
    assert m.n_truth == 0 and m.n_detections == 0 and m.error_mm.shape == (0,)
    m = match_frame([[1.0, 2.0], [3.0, 4.0]], np.zeros((0, 2)), spacing_mm=UNIT, method=method)
    assert m.missed.tolist() == [0, 1] and m.incorrect.tolist() == []
    m = match_frame([], [[1.0, 2.0]], spacing_mm=UNIT, method=method)
    assert m.missed.tolist() == [] and m.incorrect.tolist() == [0]


def test_invalid_arguments():
    with pytest.raises(ValueError, match="method"):
        match_frame([], [], spacing_mm=UNIT, method="hungarian")
    with pytest.raises(ValueError, match="cutoff_mm"):
        match_frame([], [], spacing_mm=UNIT, cutoff_mm=0.0)
    with pytest.raises(ValueError, match="truth"):
        match_frame([1.0, 2.0, 3.0], [], spacing_mm=UNIT)
    with pytest.raises(ValueError, match="detections: contains NaN"):
        match_frame([], [[np.nan, 1.0]], spacing_mm=UNIT)


def test_offsets_mm_shape_and_sign():
    dx, dy = offsets_mm([[0.0, 0.0], [1.0, 1.0]], [[2.0, 5.0]], spacing_mm=(3.0, 0.5))
    assert dx.shape == (2, 1)
    assert dx.tolist() == [[1.0], [0.5]] and dy.tolist() == [[15.0], [12.0]]


# ---------------------------------------------------------------------------------------------
# Properties

coordinate = st.floats(min_value=0.0, max_value=60.0, allow_nan=False, width=32)
point_lists = st.lists(st.tuples(coordinate, coordinate), min_size=0, max_size=8)
methods = st.sampled_from(["optimal", "greedy"])
spacings = st.tuples(
    st.floats(min_value=0.25, max_value=2.0, width=32), st.floats(min_value=0.25, max_value=2.0, width=32)
)


def as_array(points) -> np.ndarray:
    return np.array(points, dtype=np.float64).reshape(-1, 2)


@settings(max_examples=150, deadline=None)
@given(point_lists, point_lists, spacings, methods, st.randoms(use_true_random=False))
def test_invariant_to_point_order(truth, detections, spacing, method, rnd):
    t, d = as_array(truth), as_array(detections)
    pt, pd = list(range(len(t))), list(range(len(d)))
    rnd.shuffle(pt)
    rnd.shuffle(pd)
    a = match_frame(t, d, spacing_mm=spacing, cutoff_mm=5.0, method=method)
    b = match_frame(t[pt], d[pd], spacing_mm=spacing, cutoff_mm=5.0, method=method)
    assert a.n_correct == b.n_correct and a.n_missed == b.n_missed and a.n_incorrect == b.n_incorrect
    assert math.isclose(a.error_mm.sum(), b.error_mm.sum(), rel_tol=1e-9, abs_tol=1e-9)
    if method == "greedy":
        # Greedy pairs the same points (by coordinates), whatever their indices.
        def matched(m, tt, dd):
            return sorted(map(tuple, np.hstack([tt[m.truth_index], dd[m.detection_index]])))

        assert matched(a, t, d) == matched(b, t[pt], d[pd])
        np.testing.assert_array_equal(np.sort(a.error_mm), np.sort(b.error_mm))


@settings(max_examples=100, deadline=None)
@given(point_lists, spacings, methods, st.randoms(use_true_random=False))
def test_perfect_detections(truth, spacing, method, rnd):
    t = as_array(truth)
    order = list(range(len(t)))
    rnd.shuffle(order)
    m = match_frame(t, t[order], spacing_mm=spacing, cutoff_mm=5.0, method=method)
    assert m.n_correct == len(t) and m.n_missed == 0 and m.n_incorrect == 0
    assert np.all(m.error_mm == 0.0)


@st.composite
def separated_points(draw):
    """Up to 10 points in distinct 20 px cells of a 10 x 10 grid, jittered by under 2 px."""
    cells = draw(st.lists(st.integers(0, 99), min_size=1, max_size=10, unique=True))
    jitter = st.floats(min_value=-2.0, max_value=2.0, width=32)
    return np.array(
        [[20.0 * (c % 10) + 10.0 + draw(jitter), 20.0 * (c // 10) + 10.0 + draw(jitter)] for c in cells]
    )


@settings(max_examples=100, deadline=None)
@given(
    separated_points(),
    st.floats(min_value=-3.0, max_value=3.0, width=32),
    st.floats(min_value=-3.0, max_value=3.0, width=32),
    st.tuples(st.floats(0.5, 1.0, width=32), st.floats(0.5, 1.0, width=32)),
    methods,
)
def test_known_shift_gives_that_error_and_bias(truth, sx, sy, spacing, method):
    # Truth points are >= 16 px (>= 8 mm) apart and the shift is under 4.25 mm, so every truth
    # point's own shifted copy is its unique best partner.
    m = match_frame(truth, truth + [sx, sy], spacing_mm=spacing, cutoff_mm=5.0, method=method)
    row, col = spacing
    expected_dx, expected_dy = sx * col, sy * row
    assert m.n_correct == len(truth)
    np.testing.assert_array_equal(m.truth_index, m.detection_index)
    np.testing.assert_allclose(m.dx_mm, expected_dx, atol=1e-9)
    np.testing.assert_allclose(m.dy_mm, expected_dy, atol=1e-9)
    np.testing.assert_allclose(m.error_mm, math.hypot(expected_dx, expected_dy), atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(point_lists, point_lists, point_lists, methods)
def test_extra_far_points_only_lower_precision(truth, detections, far, method):
    t, d = as_array(truth), as_array(detections)
    far_points = as_array(far) + 1000.0  # more than 5 mm from every truth point
    a = match_frame(t, d, spacing_mm=UNIT, cutoff_mm=5.0, method=method)
    b = match_frame(t, np.vstack([d, far_points]), spacing_mm=UNIT, cutoff_mm=5.0, method=method)
    assert pairs(a) == pairs(b)
    np.testing.assert_array_equal(a.error_mm, b.error_mm)
    assert b.missed.tolist() == a.missed.tolist()
    assert b.n_incorrect == a.n_incorrect + len(far_points)
    if a.n_correct and len(far_points):
        assert b.n_correct / b.n_detections < a.n_correct / a.n_detections
