"""Known-answer tests for stage 11 (utmr.pipeline.tip_angle): straight channels, known angles."""

import numpy as np
import pytest

from utmr.pipeline.tip_angle import tip_angle


def channel(theta_deg, half_width=8.0, centre=(100.0, 100.0), shape=(200, 200)):
    """Straight channel through ``centre`` along direction theta (image coordinates)."""
    t = np.radians(theta_deg)
    normal = np.array([-np.sin(t), np.cos(t)])
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.abs((xx - centre[0]) * normal[0] + (yy - centre[1]) * normal[1]) <= half_width


def straight_wire(tip, direction_deg, length=20.0, step=1.0):
    """Spline samples from the tip backwards; the wire points along direction_deg at the tip."""
    d = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg))])
    s = np.arange(0.0, length + 1e-9, step)
    return np.asarray(tip, float)[None, :] - s[:, None] * d[None, :]


def angle_between(u, v):
    return np.degrees(np.arccos(np.clip(abs(float(np.dot(u, v))), 0.0, 1.0)))


@pytest.mark.parametrize("theta", [0.0, 30.0, 60.0])
@pytest.mark.parametrize("phi", [0.0, 12.0, -20.0])
def test_channel_at_known_angle(theta, phi):
    mask = channel(theta)
    tip = (100.0, 100.0)
    spline = straight_wire(tip, theta + phi)
    got = tip_angle(mask, spline, tip, box_width_px=24, box_height_px=24)
    assert got.angle_deg == pytest.approx(abs(phi), abs=1.5)
    assert got.left_angle_deg == pytest.approx(abs(phi), abs=1.5)
    assert got.right_angle_deg == pytest.approx(abs(phi), abs=1.5)
    axis = np.array([np.cos(np.radians(theta)), np.sin(np.radians(theta))])
    assert angle_between(got.left_wall_direction, axis) < 1.5
    assert angle_between(got.right_wall_direction, axis) < 1.5
    assert angle_between(got.wire_direction, [np.cos(np.radians(theta + phi)), np.sin(np.radians(theta + phi))]) < 0.01
    assert got.wire_direction @ (np.asarray(tip) - spline[-1]) > 0, "direction points to the tip"
    assert got.box == (88.0, 88.0, 112.0, 112.0)


def test_nearer_wall_and_sides():
    mask = channel(0.0)  # walls at y = 92 (top) and y = 108 (bottom), channel along +x
    tip = (100.0, 95.0)
    spline = straight_wire(tip, 10.0)  # heading right and slightly down, near the top wall
    got = tip_angle(mask, spline, tip, box_width_px=20, box_height_px=30)
    # looking along +x on screen (y down), the top wall is on the left
    assert got.nearer == "left"
    assert got.angle_deg == pytest.approx(10.0, abs=1.5)
    assert got.left_wall_point[1] == pytest.approx(92.0, abs=0.6)
    assert got.right_wall_point[1] == pytest.approx(108.0, abs=0.6)


def test_one_wall_inside_the_box():
    mask = channel(0.0, half_width=20.0)
    tip = (100.0, 115.0)  # 5 px from the bottom wall (y = 120), 35 px from the top one
    spline = straight_wire(tip, -25.0)
    got = tip_angle(mask, spline, tip, box_width_px=16, box_height_px=16)
    assert got.left_wall_direction is None and got.left_angle_deg is None
    assert got.nearer == "right"
    assert got.angle_deg == pytest.approx(25.0, abs=1.5)


def test_tip_sample_found_even_when_the_spline_runs_towards_the_tip():
    mask = channel(30.0)
    tip = (100.0, 100.0)
    spline = straight_wire(tip, 45.0)[::-1]
    got = tip_angle(mask, spline, tip, box_width_px=24, box_height_px=24)
    assert got.angle_deg == pytest.approx(15.0, abs=1.5)
    assert angle_between(got.wire_direction, [np.cos(np.radians(45)), np.sin(np.radians(45))]) < 0.01


def test_refusals():
    mask = channel(0.0)
    tip = (100.0, 100.0)
    spline = straight_wire(tip, 0.0, step=5.0)
    with pytest.raises(ValueError, match="fewer than two spline samples"):
        tip_angle(mask, spline, tip, box_width_px=4, box_height_px=4)
    with pytest.raises(ValueError, match="no vessel wall"):
        tip_angle(np.ones((200, 200), bool), spline, tip, box_width_px=24, box_height_px=24)
    with pytest.raises(ValueError, match="positive"):
        tip_angle(mask, spline, tip, box_width_px=0, box_height_px=24)
    with pytest.raises(ValueError, match="outside the tip box"):
        tip_angle(mask, spline, (150.0, 100.0), box_width_px=10, box_height_px=10)
    repeated = np.vstack([np.repeat([tip], 3, axis=0), straight_wire(tip, 0.0, step=5.0)[3:]])
    with pytest.raises(ValueError, match="no wire direction"):  # samples on one point, not a ZeroDivisionError
        tip_angle(mask, repeated, tip, box_width_px=6, box_height_px=6)
