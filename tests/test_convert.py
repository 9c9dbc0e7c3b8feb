"""Conversion to PNG, MP4 and manifest: exact 16-bit round trip, series window, atomic output."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pydicom
import pytest
from pydicom.data import get_testdata_file

from utmr.cli import main
from utmr.convert import ConversionCancelled, convert_scan
from utmr.errors import UtmrError
from utmr.scan import read_scan


@pytest.fixture(scope="module")
def kcl_scan(kcl_series):
    return read_scan(kcl_series)


def _leftovers(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


def test_16_bit_pngs_hold_the_stored_values_exactly(kcl_series, kcl_scan, tmp_path):
    out = tmp_path / "out16"
    report = convert_scan(kcl_scan, out, bits=16, video=False)
    assert report.ok and len(report.pngs) == 100
    for index in (0, 37, 99):
        png = cv2.imread(str(out / report.pngs[index]), cv2.IMREAD_UNCHANGED)
        ds = pydicom.dcmread(kcl_series / kcl_scan.sources[index])
        assert png.dtype == np.uint16 and png.shape == (320, 320)  # native matrix, no axes or padding
        np.testing.assert_array_equal(png, ds.pixel_array)
    again = read_scan(out)  # a converted folder reads back with spacing, rescale, window, times
    np.testing.assert_allclose(again.frames, kcl_scan.frames, rtol=1e-6)
    assert again.pixel_spacing_mm == kcl_scan.pixel_spacing_mm
    assert again.frame_interval_s == pytest.approx(kcl_scan.frame_interval_s)
    assert again.window == kcl_scan.window


def test_8_bit_pngs_use_one_series_window_and_the_manifest_records_it(kcl_scan, tmp_path):
    out = tmp_path / "out8"
    report = convert_scan(kcl_scan, out, bits=8)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["window"] == {"center": kcl_scan.window.center, "width": kcl_scan.window.width}
    assert manifest["pixel_spacing_mm"] == [0.9375, 0.9375]
    assert [f["source"] for f in manifest["frames"]] == kcl_scan.sources
    assert [f["index"] for f in manifest["frames"]] == list(range(100))
    for index in (0, 99):
        png = cv2.imread(str(out / report.pngs[index]), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(png, kcl_scan.window.apply(kcl_scan.frames[index]))
    video = cv2.VideoCapture(str(out / "scan.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 100
    assert video.get(cv2.CAP_PROP_FPS) == pytest.approx(1 / kcl_scan.frame_interval_s, rel=0.01)
    ok, frame = video.read()
    assert ok and frame.shape[:2] == (320, 320)


def test_refuses_non_empty_output_unless_forced(kcl_scan, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    with pytest.raises(UtmrError, match="not empty"):
        convert_scan(kcl_scan, out, video=False)
    assert (out / "keep.txt").read_text() == "precious"
    with pytest.raises(UtmrError, match=r"did not write it"):
        convert_scan(kcl_scan, out, video=False, force=True)
    assert (out / "keep.txt").read_text() == "precious"
    (out / "keep.txt").unlink()
    convert_scan(kcl_scan, out, video=False)
    convert_scan(kcl_scan, out, video=False, force=True)  # its own earlier output is replaced
    assert (out / "manifest.json").exists()
    assert _leftovers(tmp_path) == []


def test_refuses_to_write_over_its_own_source(tmp_path):
    from utmr.phantom import generate_phantom, write_phantom
    from utmr.scan import read_scan

    source = write_phantom(generate_phantom("good_contrast", n_frames=2), tmp_path / "demo")
    with pytest.raises(UtmrError, match="holds the input"):
        convert_scan(read_scan(source), source, video=False, force=True)
    assert (source / "truth.json").is_file() and (source / "IM_0001").is_file()


def test_cancelled_or_failed_run_leaves_nothing(kcl_scan, tmp_path):
    out = tmp_path / "out"
    calls = []

    def cancel_after_three():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(ConversionCancelled):
        convert_scan(kcl_scan, out, cancelled=cancel_after_three)
    assert not out.exists() and _leftovers(tmp_path) == []


def test_command_line_reports_lost_frames_and_exits_non_zero(kcl_series, tmp_path, capsys):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("IM_0011", "IM_0012"):
        shutil.copy(kcl_series / name, src / name)
    (src / "readme.txt").write_text("x")
    broken = pydicom.dcmread(kcl_series / "IM_0013")
    broken.PixelData = broken.PixelData[:1000]
    broken.save_as(src / "IM_0013")
    code = main(["convert", str(src), str(tmp_path / "out"), "--no-video"])
    err = capsys.readouterr().err
    assert code == 1
    assert "IM_0013" in err and "readme.txt" in err
    assert len(list((tmp_path / "out").glob("*.png"))) == 2
    assert main(["convert", str(src), str(tmp_path / "out")]) == 1
    assert "use --force" in capsys.readouterr().err


def test_command_line_converts_a_compressed_file(tmp_path, capsys):
    code = main(["convert", get_testdata_file("MR_small_RLE.dcm"), str(tmp_path / "o"), "--bits", "16", "--fps", "5"])
    assert code == 0
    png = cv2.imread(str(next((tmp_path / "o").glob("*.png"))), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(png, pydicom.dcmread(get_testdata_file("MR_small.dcm")).pixel_array)
    assert json.loads((tmp_path / "o" / "manifest.json").read_text())["fps"] == 5.0
