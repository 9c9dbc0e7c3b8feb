"""``utmr demo --out DIR``: writes the phantom as a DICOM series with truth.json, refuses to overwrite."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pydicom

from utmr.atomic import OUTPUT_RECORD
from utmr.cli import main
from utmr.phantom import generate_phantom
from utmr.points import check_matches_scan, load_points
from utmr.scan import read_scan


def test_demo_writes_a_series_and_truth_that_read_back(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "3", "--seed", "2"]) == 0
    printed = capsys.readouterr().out
    assert str(out) in printed and "truth.json" in printed
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_RECORD, "IM_0001", "IM_0002", "IM_0003", "truth.json"]
    scan = read_scan(out)
    truth = load_points(out / "truth.json")
    check_matches_scan(truth, scan)
    assert truth.scan == scan.name
    expected = generate_phantom("good_contrast", seed=2, n_frames=3)
    assert np.array_equal(scan.raw, expected.frames)
    assert truth.kind == "truth" and truth.extra["phantom_seed"] == 2
    assert pydicom.dcmread(out / "IM_0001").SeriesDescription == "good_contrast"


def test_demo_scenario_option(tmp_path):
    out = tmp_path / "low"
    assert main(["demo", "--out", str(out), "--scenario", "low_contrast", "--frames", "2"]) == 0
    ds = pydicom.dcmread(out / "IM_0002")
    assert (ds.Rows, ds.Columns) == (208, 156)
    assert float(ds.SliceThickness) == 20.0 and ds.ScanningSequence == "SE"


def test_demo_refuses_a_non_empty_folder_without_force(tmp_path, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["demo", "--out", str(out), "--frames", "1"]) == 1
    error = capsys.readouterr().err
    assert "not empty" in error and str(out) in error and "--force" in error
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert main(["demo", "--out", str(out), "--frames", "1", "--force"]) == 1  # not a folder utmr wrote
    assert "did not write" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    (out / "notes.txt").unlink()
    assert main(["demo", "--out", str(out), "--frames", "2"]) == 0
    assert main(["demo", "--out", str(out), "--frames", "1", "--force"]) == 0  # its own earlier output
    assert sorted(p.name for p in out.iterdir()) == [OUTPUT_RECORD, "IM_0001", "truth.json"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left


def test_demo_rejects_a_bad_frame_count(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "x"), "--frames", "0"]) == 1
    assert "--frames 0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_demo_exact_stable_command_line(tmp_path):
    """FORMATS.md: ``utmr demo --out DIR`` must work exactly like that (default 40 frames)."""
    out = tmp_path / "exact"
    done = subprocess.run([sys.executable, "-m", "utmr", "demo", "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert len([p for p in out.iterdir() if p.name.startswith("IM_")]) == 40
    assert load_points(out / "truth.json").n_frames == 40
