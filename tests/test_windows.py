"""Known-answer tests for the square windows shared by the candidate stages (utmr.pipeline.windows)."""

import numpy as np

from utmr.pipeline.windows import square_in_frame, square_indices, square_offsets, square_window


def test_offsets_run_row_by_row():
    dx, dy, fx, fy, both = square_offsets(1)
    assert dx.tolist() == [-1, 0, 1, -1, 0, 1, -1, 0, 1]
    assert dy.tolist() == [-1, -1, -1, 0, 0, 0, 1, 1, 1]
    assert np.array_equal(both, np.column_stack([fx, fy])) and not both.flags.writeable


def test_indices_read_the_square_and_clamp_at_the_border():
    image = np.arange(5 * 6).reshape(5, 6)  # value = flat index
    inner = square_indices(image.shape, np.array([[2, 2]]), 1)
    assert image.ravel()[inner].reshape(3, 3).tolist() == image[1:4, 1:4].tolist()
    corner = square_indices(image.shape, np.array([[0, 0], [2, 2]]), 1)
    assert image.ravel()[corner[0]].reshape(3, 3).tolist() == [[0, 0, 1], [0, 0, 1], [6, 6, 7]]
    assert np.array_equal(corner[1], inner[0])


def test_in_frame_marks_the_clamped_pixels():
    inside = square_in_frame((5, 6), np.array([[0, 0], [5, 4], [2, 2]]), 1).reshape(3, 3, 3)
    assert inside[0].tolist() == [[False, False, False], [False, True, True], [False, True, True]]
    assert inside[1].tolist() == [[True, True, False], [True, True, False], [False, False, False]]
    assert inside[2].all()


def test_square_window_says_which_pixels_are_inside_only_when_some_are_not():
    flat, in_frame = square_window((5, 6), np.array([[2, 2]]), 1)
    assert in_frame is None and np.array_equal(flat, square_indices((5, 6), np.array([[2, 2]]), 1))
    flat, in_frame = square_window((5, 6), np.array([[0, 0], [2, 2]]), 1)
    assert np.array_equal(in_frame, square_in_frame((5, 6), np.array([[0, 0], [2, 2]]), 1))
    assert in_frame[1].all() and not in_frame[0].all()
