"""Tests for utmr.compare.plots: the figures hold the run's data and render to real PNGs."""

from __future__ import annotations

import io

import matplotlib.image
import numpy as np
import pytest
from matplotlib.figure import Figure

from utmr.compare import score_run
from utmr.compare.plots import (
    error_histogram_figure,
    error_scatter_figure,
    figure_png,
    per_frame_figure,
    runs_error_figure,
)
from utmr.points import FramePoints, PointsFile


def make(kind, frames, spacing=(1.0, 1.0)):
    return PointsFile(
        kind, "t", (100, 100), spacing,
        [FramePoints(i, f"IM_{i}", np.array(p, float).reshape(-1, 2)) for i, p in enumerate(frames)],
    )


TRUTH = [[[10, 10], [40, 10]], [[10, 10]], [[20, 20], [60, 60]], [[30, 30]]]
DETECTIONS = [[[11, 10], [40, 12]], [], [[20, 23], [80, 80], [90, 90]], [[30, 34]]]


@pytest.fixture
def run():
    return score_run(make("truth", TRUTH), make("detections", DETECTIONS), label="run1")


def decode(png: bytes) -> np.ndarray:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    return matplotlib.image.imread(io.BytesIO(png), format="png")


def test_per_frame_figure_holds_counts_and_error(run):
    figure = per_frame_figure(run)
    assert isinstance(figure, Figure)
    counts, errors = figure.axes
    true_line, correct_line, incorrect_line = counts.lines
    assert [line.get_label() for line in counts.lines] == ["true", "correct", "incorrect"]
    assert true_line.get_xdata().tolist() == [0, 1, 2, 3]
    assert true_line.get_ydata().tolist() == [2, 1, 2, 1]
    assert correct_line.get_ydata().tolist() == [2, 0, 1, 1]
    assert incorrect_line.get_ydata().tolist() == [0, 0, 2, 0]
    np.testing.assert_allclose(errors.lines[0].get_ydata(), [1.5, np.nan, 3.0, 4.0])
    assert errors.get_ylabel() == "mean error (mm)"


def test_histogram_counts_every_pair_within_the_cutoff(run):
    figure = error_histogram_figure(run, bins=10)
    axes = figure.axes[0]
    heights = [p.get_height() for p in axes.patches]
    assert len(heights) == 10 and sum(heights) == run.pairs.error_mm.size == 4
    edges = [p.get_x() for p in axes.patches]
    assert edges[0] == 0.0 and edges[-1] + axes.patches[-1].get_width() == pytest.approx(run.cutoff_mm)
    # Errors: frame 0 gives 1 and 2 mm, frame 2 gives 3 mm, frame 3 gives 4 mm.
    assert heights == [0, 0, 1, 0, 1, 0, 1, 0, 1, 0]
    assert axes.lines[0].get_xdata()[0] == pytest.approx(run.error.mean_mm)
    assert axes.lines[1].get_xdata()[0] == pytest.approx(run.error.median_mm)


def test_scatter_shows_offsets_and_bias(run):
    figure = error_scatter_figure(run)
    axes = figure.axes[0]
    offsets = axes.collections[0].get_offsets()
    np.testing.assert_allclose(offsets[:, 0], run.pairs.dx_mm)
    np.testing.assert_allclose(offsets[:, 1], run.pairs.dy_mm)
    bias = [line for line in axes.lines if line.get_label().startswith("bias")][0]
    assert bias.get_xdata()[0] == pytest.approx(run.error.bias_dx_mm)
    assert bias.get_ydata()[0] == pytest.approx(run.error.bias_dy_mm)
    bottom, top = axes.get_ylim()
    assert bottom > top  # dy grows downwards, as in the image


def test_runs_error_figure_has_a_box_per_run(run):
    other = score_run(make("truth", TRUTH), make("detections", TRUTH), label="perfect")
    figure = runs_error_figure([run, other])
    axes = figure.axes[0]
    assert [t.get_text() for t in axes.get_xticklabels()] == ["run1", "perfect"]
    medians = [line for line in axes.lines if line.get_color() in ("C1", "#ff7f0e")]
    assert len(medians) == 2
    assert medians[0].get_ydata()[0] == pytest.approx(np.median(run.pairs.error_mm))
    assert medians[1].get_ydata()[0] == 0.0


def test_pngs_are_real_images_with_content(run):
    for make_figure in (per_frame_figure, error_histogram_figure, error_scatter_figure):
        image = decode(figure_png(make_figure(run), dpi=50))
        height, width = image.shape[:2]
        width_in, height_in = make_figure(run).get_size_inches()
        assert (width, height) == (round(width_in * 50), round(height_in * 50))
        assert image[..., :3].std() > 0.05  # not a blank canvas


def test_figures_for_a_run_without_pairs():
    empty = score_run(make("truth", TRUTH), make("detections", [[], [], [], []]), label="none")
    for make_figure in (per_frame_figure, error_histogram_figure, error_scatter_figure):
        decode(figure_png(make_figure(empty), dpi=30))
    axes = error_histogram_figure(empty).axes[0]
    assert sum(p.get_height() for p in axes.patches) == 0
    assert any(t.get_text() == "no matched pairs" for t in axes.texts)
