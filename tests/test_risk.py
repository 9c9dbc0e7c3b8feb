"""Known-answer tests for stage 12 (utmr.pipeline.risk): the colour ramp and the overlay."""

import numpy as np
import pytest

from utmr.pipeline.risk import GREEN, MARKER_RGB, RED, YELLOW, draw_overlay, risk_colors

LEVELS = dict(safe_mm=5.0, medium_mm=3.0, danger_mm=1.0)


def colour_at(d):
    """Colour of a segment whose two ends are both at d mm."""
    return tuple(risk_colors([d, d], **LEVELS)[0].tolist())


def test_colours_at_the_thresholds_and_beyond():
    assert colour_at(5.0) == GREEN
    assert colour_at(50.0) == GREEN
    assert colour_at(3.0) == YELLOW
    assert colour_at(1.0) == RED
    assert colour_at(0.0) == RED


def test_ramp_midpoints_are_linear():
    mid_upper = np.floor((np.array(GREEN) + np.array(YELLOW)) / 2 + 0.5).astype(int)
    mid_lower = np.floor((np.array(YELLOW) + np.array(RED)) / 2 + 0.5).astype(int)
    assert colour_at(4.0) == tuple(mid_upper.tolist())
    assert colour_at(2.0) == tuple(mid_lower.tolist())
    quarter = np.floor(np.array(YELLOW) + 0.25 * (np.array(GREEN) - np.array(YELLOW)) + 0.5).astype(int)
    assert colour_at(3.5) == tuple(quarter.tolist())


def test_each_segment_takes_its_nearer_end():
    colours = risk_colors([10.0, 0.0, 10.0, 3.0], **LEVELS)
    assert colours.shape == (3, 3) and colours.dtype == np.uint8
    assert [tuple(c) for c in colours.tolist()] == [RED, RED, YELLOW]


def test_ramp_validation():
    with pytest.raises(ValueError, match="danger < medium < safe"):
        risk_colors([1.0, 2.0], safe_mm=3.0, medium_mm=3.0, danger_mm=1.0)
    with pytest.raises(ValueError, match="danger < medium < safe"):
        risk_colors([1.0, 2.0], safe_mm=5.0, medium_mm=3.0, danger_mm=4.0)
    with pytest.raises(ValueError, match="finite"):
        risk_colors([1.0, np.nan], **LEVELS)
    assert risk_colors([2.0], **LEVELS).shape == (0, 3)


def test_overlay_draws_at_native_size_without_touching_the_input():
    img = np.full((40, 60), 50, np.uint8)
    spline = np.column_stack([np.linspace(10, 50, 5), np.full(5, 20.0)])
    colours = np.tile(np.array(RED, np.uint8), (4, 1))
    out = draw_overlay(img, spline_xy=spline, segment_rgb=colours, markers_xy=np.zeros((0, 2)))
    assert out.shape == (40, 60, 3) and out.dtype == np.uint8
    column = out[:, 30].astype(int)
    assert int(np.argmax(column[:, 0] - column[:, 1])) == 20, "the line is centred on row 20"
    assert column[20, 0] - column[20, 1] > 150
    assert tuple(out[5, 5].tolist()) == (50, 50, 50)
    assert np.all(img == 50)


def test_overlay_scale_maps_pixel_centres():
    img = np.full((40, 60), 50, np.uint8)
    markers = np.array([[30.0, 20.0]])
    out = draw_overlay(img, spline_xy=np.zeros((0, 2)), segment_rgb=np.zeros((0, 3)), markers_xy=markers, scale=4)
    assert out.shape == (160, 240, 3)
    # native (30, 20) is the centre of the 4 x 4 block starting at (120, 80): (121.5, 81.5)
    ys, xs = np.nonzero(np.all(out == MARKER_RGB, axis=2) | (out[..., 2] > 150))
    assert xs.mean() == pytest.approx(121.5, abs=0.5)
    assert ys.mean() == pytest.approx(81.5, abs=0.5)


def test_overlay_with_every_item():
    img = np.full((60, 80), 90, np.uint8)
    spline = np.column_stack([np.linspace(10, 70, 13), np.linspace(10, 50, 13)])
    colours = risk_colors(np.linspace(0, 6, 13), **LEVELS)
    out = draw_overlay(
        img, spline_xy=spline, segment_rgb=colours, markers_xy=spline[::4], tip_xy=spline[0],
        tip_box=(0.0, 0.0, 20.0, 20.0), min_point=spline[0], min_wall_xy=spline[0] + [0, -5],
        min_label="0.0 mm", angle_label="12.0 deg", candidates_xy=spline[::2], scale=2,
    )
    assert out.shape == (120, 160, 3)
    assert (out != 90).any(axis=2).sum() > 300


def test_overlay_refusals():
    img = np.zeros((10, 10), np.uint8)
    with pytest.raises(ValueError, match="segment colours"):
        draw_overlay(img, spline_xy=np.zeros((3, 2)), segment_rgb=np.zeros((3, 3)), markers_xy=[])
    with pytest.raises(ValueError, match="scale"):
        draw_overlay(img, spline_xy=np.zeros((0, 2)), segment_rgb=np.zeros((0, 3)), markers_xy=[], scale=1.5)
    with pytest.raises(ValueError, match="uint8"):
        draw_overlay(img.astype(float), spline_xy=np.zeros((0, 2)), segment_rgb=np.zeros((0, 3)), markers_xy=[])
