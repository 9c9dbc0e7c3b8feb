"""What the player draws and states about a chain result (utmr.gui.overlay), without Qt."""

import numpy as np
import pytest

from utmr.gui.overlay import colour_runs, export_frame, measurements, reason_summary, stage_label, timing_rows, wire_segments
from utmr.pipeline.chain import UNKNOWN_RGB, Chain
from utmr.pipeline.params import Params
from utmr.pipeline.result import IMAGE_NAMES
from utmr.pipeline.schema import SCHEMA


def tube_frame():
    """A bright vertical vessel 40 px wide with five dark 3 px voids along its centre line."""
    image = np.full((120, 100), 20, np.uint8)
    image[:, 30:70] = 200
    for y in (20, 40, 60, 80, 100):
        image[y - 1:y + 2, 49:52] = 30
    return image


@pytest.fixture(scope="module")
def result():
    return Chain(Params.defaults()).run(tube_frame(), spacing_mm=(0.5, 0.5), seed_xy=(40.0, 60.0), frame_index=3)


def test_measurements_of_a_centred_wire(result):
    assert result.wire is not None, result.reasons
    m = measurements(result)
    assert m.n_markers == 5
    assert m.min_distance_mm == pytest.approx(result.min_distance_mm)
    assert 7.0 < m.min_distance_mm < 12.0  # about 19.5 px from either wall at 0.5 mm/px
    text = "\n".join(m.lines())
    assert "5 markers" in text and f"{m.min_distance_mm:.2f} mm" in text


def test_wire_segments_have_one_colour_per_segment(result):
    spline, colors = wire_segments(result)
    assert colors.shape == (len(spline) - 1, 3) and colors.dtype == np.uint8
    no_risk = Chain(Params.defaults().replace({"risk.enabled": False})).run(
        tube_frame(), spacing_mm=(0.5, 0.5), seed_xy=(40.0, 60.0))
    _, grey = wire_segments(no_risk)
    assert (grey == np.array(UNKNOWN_RGB)).all()


def test_export_frame_is_the_scaled_overlay(result):
    picture = export_frame(result, scale=2)
    assert picture.shape == (240, 200, 3) and picture.dtype == np.uint8
    assert not np.array_equal(picture[..., 0], picture[..., 1])  # coloured drawing on a grey frame


def test_timing_rows_cover_every_stage_in_order(result):
    rows = timing_rows(result)
    assert [name for name, _ in rows] == [s.name for s in SCHEMA] + ["total"]
    assert dict(rows)["second_pass"] == "off"  # off by default
    assert dict(rows)["filter"].endswith(" ms")


def test_reason_summary_names_root_causes_first():
    reasons = {"second_pass": "switched off", "wire": "fewer than 2 markers",
               "walls": "needs the wire; wire: fewer than 2 markers", "tip": "needs the wire"}
    assert reason_summary(reasons) == "wire: fewer than 2 markers; so no walls, tip"
    assert reason_summary({"second_pass": "switched off"}) == ""


def test_every_image_has_a_label():
    labels = [stage_label(name) for name in IMAGE_NAMES]
    assert len(set(labels)) == len(labels)
    assert stage_label("new_image") == "New image"


def test_colour_runs_join_segments_of_one_colour():
    spline = np.column_stack([np.arange(6.0), np.zeros(6)])
    colours = np.array([[0, 200, 0], [2, 198, 1], [255, 210, 0], [255, 210, 0], [230, 0, 0]], np.uint8)
    runs = colour_runs(spline, colours)
    assert [len(points) for points, _ in runs] == [3, 3, 2]
    assert [rgb for _, rgb in runs] == [(0, 200, 0), (255, 210, 0), (230, 0, 0)]
    assert np.array_equal(runs[0][0][-1], runs[1][0][0])  # runs meet
    assert colour_runs(spline[:1], colours[:0]) == []
