"""Tests for the ``utmr compare`` command, end to end through utmr.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from utmr.cli import main
from utmr.points import FramePoints, PointsFile, save_points


def make(kind, frames, spacing=(1.0, 1.0), unlabelled=()):
    return PointsFile(
        kind, "t", (100, 100), spacing,
        [
            FramePoints(i, f"IM_{i}", np.array(p, float).reshape(-1, 2),
                        status="unlabelled" if i in unlabelled else None)
            for i, p in enumerate(frames)
        ],
    )


# Frame 1 is the case where greedy and optimal differ (greedy loses a match at cutoff 2.5 mm).
TRUTH = [[[10, 10], [40, 10]], [[50, 50], [53.5, 50]], [[20, 20]], [[70, 70]]]
DETECTIONS = [[[11, 10], [40, 12]], [[51.5, 50], [47.8, 50]], [[20, 21]], []]


@pytest.fixture
def files(tmp_path):
    save_points(make("truth", TRUTH, unlabelled={3}), tmp_path / "truth.json")
    save_points(make("detections", DETECTIONS), tmp_path / "det.json")
    save_points(make("detections", [[[12, 10]], [], [[20, 20]], []]), tmp_path / "other.json")
    return tmp_path


def test_compare_prints_summary_and_writes_report(files, capsys):
    out = files / "report"
    rc = main(["compare", str(files / "truth.json"), str(files / "det.json"), "--cutoff-mm", "2.5",
               "--out", str(out)])
    printed = capsys.readouterr()
    assert rc == 0 and printed.err == ""
    assert "optimal matching, cutoff 2.5 mm" in printed.out
    assert "frames scored 3, skipped 1 unlabelled" in printed.out
    assert "truth 5  detections 5  correct 5  missed 0  incorrect 0" in printed.out
    assert f"report written to {out}" in printed.out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"][0]["correct"] == 5 and summary["runs"][0]["cutoff_mm"] == 2.5
    assert summary["runs"][0]["detections"] == str(files / "det.json")
    assert (out / "per_frame.csv").read_text().count("\n") == 4
    assert "| det |" in (out / "table.md").read_text()


def test_greedy_method(files, capsys):
    rc = main(["compare", str(files / "truth.json"), str(files / "det.json"), "--cutoff-mm", "2.5",
               "--method", "greedy"])
    assert rc == 0
    assert "correct 4  missed 1  incorrect 1" in capsys.readouterr().out


def test_several_runs(files, capsys):
    out = files / "report"
    rc = main(["compare", str(files / "truth.json"), str(files / "det.json"), str(files / "other.json"),
               "--label", "A", "--label", "B", "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0
    assert printed.startswith("A: ") and "\nB: " in printed
    assert "Welch t-test B vs A: " in printed
    assert (out / "A" / "per_frame.csv").is_file() and (out / "B" / "per_frame.png").is_file()
    assert [r["label"] for r in json.loads((out / "summary.json").read_text())["runs"]] == ["A", "B"]


def test_mismatched_spacing_fails_naming_the_file(files, capsys):
    save_points(make("detections", DETECTIONS, spacing=(1.0, 0.5)), files / "bad.json")
    out = files / "report"
    rc = main(["compare", str(files / "truth.json"), str(files / "bad.json"), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.count("\n") == 1
    assert f"{files / 'bad.json'}: does not match the truth: pixel_spacing_mm [1.0, 0.5]" in err
    assert not out.exists()


def test_unreadable_file_fails_naming_it(files, capsys):
    (files / "broken.json").write_text("{")
    rc = main(["compare", str(files / "truth.json"), str(files / "broken.json")])
    err = capsys.readouterr().err
    assert rc == 1 and f"{files / 'broken.json'}: not valid JSON" in err


def test_swapped_arguments_are_refused(files, capsys):
    rc = main(["compare", str(files / "det.json"), str(files / "truth.json")])
    assert rc == 1 and "the first file must be the truth" in capsys.readouterr().err


def test_non_empty_out_is_refused_unless_force(files, capsys):
    out = files / "report"
    out.mkdir()
    (out / "old.txt").write_text("old")
    args = ["compare", str(files / "truth.json"), str(files / "det.json"), "--out", str(out)]
    assert main(args) == 1
    assert "folder is not empty" in capsys.readouterr().err
    assert (out / "old.txt").exists()
    assert main(args + ["--force"]) == 1  # never deletes a file utmr did not write
    assert "did not write" in capsys.readouterr().err and (out / "old.txt").exists()
    (out / "old.txt").unlink()
    assert main(args) == 0
    assert main(args + ["--force"]) == 0  # its own earlier report is replaced
    assert (out / "summary.json").is_file()


def test_label_count_must_match(files, capsys):
    rc = main(["compare", str(files / "truth.json"), str(files / "det.json"), "--label", "A", "--label", "B"])
    assert rc == 1 and "--label: given 2 times for 1 DETECTIONS files" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["0", "-1", "nan", "five"])
def test_bad_cutoff_is_a_usage_error(files, value, capsys):
    with pytest.raises(SystemExit) as caught:
        main(["compare", str(files / "truth.json"), str(files / "det.json"), "--cutoff-mm", value])
    assert caught.value.code == 2
    assert "--cutoff-mm" in capsys.readouterr().err


def test_other_scan_name_is_a_warning(files, capsys):
    other = make("detections", DETECTIONS)
    other.scan = "another scan"
    save_points(other, files / "elsewhere.json")
    rc = main(["compare", str(files / "truth.json"), str(files / "elsewhere.json")])
    err = capsys.readouterr().err
    assert rc == 0
    assert f"warning: {files / 'elsewhere.json'} is for scan 'another scan', {files / 'truth.json'} for 't'" in err


def test_out_may_not_hold_the_inputs(files, capsys):
    args = ["compare", str(files / "truth.json"), str(files / "det.json"), "--out", str(files), "--force"]
    assert main(args) == 1
    assert "holds the input" in capsys.readouterr().err and (files / "truth.json").is_file()
