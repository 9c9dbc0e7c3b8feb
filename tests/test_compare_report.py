"""Tests for utmr.compare.report: CSV, summary JSON, Markdown table, folder layout, atomicity."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from utmr.atomic import OUTPUT_RECORD
from utmr.compare import score_run
from utmr.compare import plots as plots_module
from utmr.compare.report import (
    PER_FRAME_COLUMNS,
    format_summary,
    per_frame_csv,
    run_t_tests,
    runs_table_markdown,
    summary_dict,
    write_report,
)
from utmr.errors import UtmrError
from utmr.points import FramePoints, PointsFile


def make(kind, frames, unlabelled=()):
    return PointsFile(
        kind, "t", (100, 100), (1.0, 1.0),
        [
            FramePoints(i, f"IM_{i}", np.array(p, float).reshape(-1, 2),
                        status="unlabelled" if i in unlabelled else None)
            for i, p in enumerate(frames)
        ],
    )


TRUTH = make("truth", [[[10, 10], [40, 10]], [[10, 10]], [[20, 20]], [[30, 30]], [[50, 50]]], unlabelled={4})
GOOD = make("detections", [[[11, 10], [40, 12]], [], [[20, 23], [80, 80]], [[30, 34]], []])
SHIFTED = make("detections", [[[10.5, 10.5], [40.5, 10.5]], [[10.5, 10.5]], [[20.5, 20.5]], [[30.5, 30.5]], []])


@pytest.fixture
def good():
    return score_run(TRUTH, GOOD, label="good", truth_name="truth.json", detections_name="good.json")


@pytest.fixture
def shifted():
    return score_run(TRUTH, SHIFTED, label="shifted", truth_name="truth.json", detections_name="shifted.json")


def test_per_frame_csv(good):
    rows = list(csv.reader(io.StringIO(per_frame_csv(good))))
    assert tuple(rows[0]) == PER_FRAME_COLUMNS
    assert rows[1:] == [
        ["0", "IM_0", "2", "2", "2", "0", "0", "1", "1", "1.5"],
        ["1", "IM_1", "1", "0", "0", "1", "0", "0", "", ""],
        ["2", "IM_2", "1", "2", "1", "0", "1", "1", "0.5", "3"],
        ["3", "IM_3", "1", "1", "1", "0", "0", "1", "1", "4"],
    ]


def test_summary_dict(good, shifted):
    doc = summary_dict([good, shifted])
    assert doc["format"] == "utmr.compare.summary" and doc["version"] == 1
    first = doc["runs"][0]
    assert first["label"] == "good" and first["truth"] == "truth.json" and first["detections"] == "good.json"
    assert first["frames_scored"] == 4 and first["frames_skipped_unlabelled"] == 1
    assert first["skipped_frames"] == [4]
    assert (first["truth_points"], first["detections_points"], first["correct"], first["missed"],
            first["incorrect"]) == (5, 5, 4, 1, 1)
    assert first["recall"] == pytest.approx(0.8) and first["precision"] == pytest.approx(0.8)
    assert first["frames_without_detection"] == [1]
    assert first["error_mm"]["mean"] == pytest.approx(2.5) and first["error_mm"]["n"] == 4
    assert first["error_mm"]["bias_dx"] == pytest.approx(0.25)
    assert first["shapiro_wilk"]["p_value"] == pytest.approx(good.normality.p_value)
    # Every shifted pair has the same error: Shapiro–Wilk is skipped, its numbers are null.
    assert doc["runs"][1]["shapiro_wilk"]["p_value"] is None
    assert doc["runs"][1]["shapiro_wilk"]["skipped"] == "all errors are equal"
    assert doc["runs"][1]["error_mm"]["sd"] == pytest.approx(0.0, abs=1e-12)
    [test] = doc["t_tests"]
    assert test["run"] == "shifted" and test["reference"] == "good"
    assert test["p_value"] == pytest.approx(run_t_tests([good, shifted])[1].p_value)
    json.dumps(doc, allow_nan=False)  # no NaN anywhere


def test_table_has_the_thesis_columns(good, shifted):
    table = runs_table_markdown([good, shifted])
    lines = table.splitlines()
    header = "| run | SD (mm) | mean (mm) | RMS (mm) | Shapiro–Wilk | t-test | correct % | wrong % |"
    assert header in lines
    row_good = next(line for line in lines if line.startswith("| good |"))
    cells = [c.strip() for c in row_good.strip("|").split("|")]
    assert cells[1] == f"{good.error.sd_mm:.2f}" and cells[2] == "2.50"
    assert cells[3] == f"{good.error.rms_mm:.2f}"
    assert cells[4].startswith("W = ") and cells[5] == "reference"
    assert cells[6] == "80.0" and cells[7] == "20.0"
    row_shifted = next(line for line in lines if line.startswith("| shifted |"))
    cells = [c.strip() for c in row_shifted.strip("|").split("|")]
    assert cells[4] == "not run (all errors are equal)"
    assert cells[5].startswith("p = ") and cells[5].endswith("vs good")
    assert cells[6] == "100.0" and cells[7] == "0.0"
    assert "## What the p-values mean" in table
    assert run_t_tests([good, shifted])[1].sentence in table


def test_format_summary(good):
    text = format_summary(good)
    assert "frames scored 4, skipped 1 unlabelled" in text
    assert "truth 5  detections 5  correct 4  missed 1  incorrect 1" in text
    assert "recall 80.0%" in text and "frames without detection 1 (1)" in text
    assert "mean 2.50" in text and "dx 0.25" in text


def test_write_report_single_run(tmp_path, good):
    out = write_report([good], tmp_path / "report")
    assert sorted(p.name for p in out.iterdir()) == [
        OUTPUT_RECORD, "error_histogram.png", "error_scatter.png", "per_frame.csv", "per_frame.png", "summary.json",
        "table.md",
    ]
    assert (out / "per_frame.csv").read_text() == per_frame_csv(good)
    assert json.loads((out / "summary.json").read_text()) == json.loads(json.dumps(summary_dict([good])))
    assert (out / "table.md").read_text() == runs_table_markdown([good])
    for name in ("per_frame.png", "error_histogram.png", "error_scatter.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_write_report_several_runs(tmp_path, good, shifted):
    out = write_report([good, shifted], tmp_path / "report")
    assert sorted(p.name for p in out.iterdir()) == [
        OUTPUT_RECORD, "good", "runs_error.png", "shifted", "summary.json", "table.md"]
    for run in ("good", "shifted"):
        assert sorted(p.name for p in (out / run).iterdir()) == [
            "error_histogram.png", "error_scatter.png", "per_frame.csv", "per_frame.png",
        ]
    assert len(json.loads((out / "summary.json").read_text())["runs"]) == 2


def test_same_labels_get_distinct_folders(tmp_path, good):
    out = write_report([good, good], tmp_path / "report")
    assert {"good", "good_2"} <= {p.name for p in out.iterdir()}


def test_write_report_refuses_non_empty_unless_force(tmp_path, good, shifted):
    out = tmp_path / "report"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    with pytest.raises(UtmrError, match="not empty"):
        write_report([good], out)
    assert (out / "mine.txt").read_text() == "keep me"
    with pytest.raises(UtmrError, match="did not write it"):
        write_report([shifted], out, force=True)
    assert (out / "mine.txt").read_text() == "keep me"
    (out / "mine.txt").unlink()
    write_report([good, shifted], out)
    write_report([shifted], out, force=True)  # its own earlier report, with run folders, is replaced
    assert not (out / "good").exists()
    assert json.loads((out / "summary.json").read_text())["runs"][0]["label"] == "shifted"


def test_failed_report_leaves_nothing_behind(tmp_path, good, monkeypatch):
    def broken(figure, *, dpi=100):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(plots_module, "figure_png", broken)
    with pytest.raises(RuntimeError):
        write_report([good], tmp_path / "report")
    assert list(tmp_path.iterdir()) == []
