"""utmr detect (and utmr bench) from the command line: output file, overrides, refusals."""

import json

import cv2
import numpy as np
import pytest

from utmr.cli import main
from utmr.pipeline import Params, save_preset
from utmr.pipeline.chain import Cancelled, detect_scan
from utmr.points import load_points
from utmr.scan import Scan

SHAPE = (120, 100)
DOT_Y = (35.0, 50.0, 65.0, 80.0)


def _centre_x(y):
    return 50.0 + 12.0 * np.sin(y / 30.0)


def _frame(seed, with_dots=True):
    rng = np.random.default_rng(seed)
    image = np.full(SHAPE, 30, np.float32)
    ys = np.arange(5, 115)
    cv2.polylines(image, [np.column_stack([_centre_x(ys), ys]).astype(np.int32)], False, 200, 16)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for y in DOT_Y if with_dots else ():
        image -= 150 * np.exp(-((xx - _centre_x(y)) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + rng.normal(0, 3, SHAPE)
    return np.clip(image, 0, 255).astype(np.uint8)


@pytest.fixture()
def png_scan(tmp_path):
    folder = tmp_path / "scan"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"frame_{i}.png"), _frame(i, with_dots=i != 2))
    return folder


@pytest.fixture()
def preset(tmp_path):
    return save_preset(Params.defaults(), tmp_path / "p.json")


def test_detect_writes_a_detections_file(png_scan, preset, tmp_path, capsys):
    out = tmp_path / "det.json"
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out)]) == 0
    points = load_points(out)
    assert points.kind == "detections" and points.n_frames == 3 and points.image_size == (100, 120)
    truth = np.array([[_centre_x(y), y] for y in DOT_Y])
    for frame in points.frames[:2]:
        assert len(frame.points) == len(DOT_Y)
        d = np.hypot(*(frame.points[:, None, :] - truth[None]).transpose(2, 0, 1))
        assert d.min(axis=1).max() < 0.5
        assert frame.extra["tip"] == frame.points[0].tolist()
        assert len(frame.extra["spline"]) == 10 * (len(DOT_Y) - 1) + 1
        assert len(frame.extra["wall_distance_mm"]) == len(frame.extra["spline"])
        assert isinstance(frame.extra["tip_angle_deg"], float) and frame.extra["seconds"] > 0
    assert len(points.frames[2].points) == 0 and points.frames[2].extra["tip"] is None
    assert [f.source for f in points.frames] == ["frame_0.png", "frame_1.png", "frame_2.png"]
    captured = capsys.readouterr()
    assert "3 frames, 8 markers, 2 frames with markers" in captured.out


def test_detect_refuses_an_existing_output_without_force(png_scan, preset, tmp_path, capsys):
    out = tmp_path / "det.json"
    out.write_text("keep me", encoding="utf-8")
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out)]) == 1
    assert "already exists" in capsys.readouterr().err and out.read_text(encoding="utf-8") == "keep me"
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out), "--force"]) == 0
    assert load_points(out).kind == "detections"


def test_set_overrides_and_the_params_in_the_file(png_scan, preset, tmp_path):
    out = tmp_path / "det.json"
    code = main(["detect", str(png_scan), "--params", str(preset), "--out", str(out),
                 "--set", "blobs.enabled=false", "--set", "risk.safe_mm=6"])
    assert code == 0
    points = load_points(out)
    assert all(len(f.points) == 0 for f in points.frames)
    stages = points.extra["params"]["stages"]
    assert stages["blobs"]["enabled"] is False and stages["risk"]["safe_mm"] == 6.0


def test_seed_outside_the_vessel_is_reported_per_frame_not_raised(png_scan, preset, tmp_path):
    out = tmp_path / "det.json"
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out), "--seed", "2,2"]) == 0
    assert all(len(f.points) == 0 for f in load_points(out).frames)


@pytest.mark.parametrize("args, message", [
    (["--set", "edges.low_threshold=5000"], "5000 is above the maximum 1000"),
    (["--set", "nope.x=1"], "unknown stage 'nope'"),
    (["--seed", "12"], "--seed '12': expected X,Y"),
    (["--seed", "1e999,3"], "--seed '1e999,3': coordinates must be finite"),
    (["--seed", "nan,3"], "--seed 'nan,3': coordinates must be finite"),
    (["--seed", "100,30"], "--seed (100, 30) lies outside the 100 x 120 frames of"),
    (["--seed", "40,119.6"], "--seed (40, 119.6) lies outside the 100 x 120 frames of"),
])
def test_bad_arguments_fail_with_one_line(png_scan, preset, tmp_path, capsys, args, message):
    out = tmp_path / "det.json"
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out), *args]) == 1
    err = capsys.readouterr().err
    assert message in err and err.startswith("utmr detect: error:") and not out.exists()


def test_a_preset_seed_outside_the_frames_names_the_preset(png_scan, tmp_path, capsys):
    params = Params.defaults().replace(mask={"seed": [160.0, 230.0]})
    preset = save_preset(params, tmp_path / "big.json")
    out = tmp_path / "det.json"
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "big.json: stages.mask.seed (160, 230) lies outside the 100 x 120 frames" in err and not out.exists()
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(out), "--seed", "50,60"]) == 0
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(tmp_path / "off.json"),
                 "--set", "mask.enabled=false"]) == 0


def test_file_system_errors_are_one_line_naming_the_path(png_scan, preset, tmp_path, capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(folder), "--force"]) == 1
    assert capsys.readouterr().err.strip() == f"utmr detect: error: {folder}: is a folder; give the name of a file to write"
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["detect", str(png_scan), "--params", str(preset), "--out", str(blocker / "det.json")]) == 1
    err = capsys.readouterr().err.split("\r")[-1]  # after the progress bar
    assert err.strip() == f"utmr detect: error: {blocker / 'det.json'}: cannot write it: {blocker} is a file, not a folder"


def test_bad_preset_names_the_file(png_scan, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    doc = Params.defaults().to_document()
    doc["stages"]["edges"]["aperture"] = 4
    bad.write_text(json.dumps(doc), encoding="utf-8")
    assert main(["detect", str(png_scan), "--params", str(bad), "--out", str(tmp_path / "o.json")]) == 1
    assert "bad.json: stages.edges.aperture: 4 is not one of 3, 5, 7" in capsys.readouterr().err


def test_detect_scan_reports_progress_and_can_be_cancelled():
    scan = Scan.from_arrays(np.stack([_frame(i).astype(np.float32) for i in range(3)]), name="mem")
    seen = []
    points = detect_scan(scan, Params.defaults(), progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)] and points.scan == "mem"
    asked = []

    def cancel():
        asked.append(True)
        return len(asked) > 1

    with pytest.raises(Cancelled, match="cancelled after 1 of 3 frames"):
        detect_scan(scan, Params.defaults(), cancel=cancel)


def test_bench_prints_a_table_for_a_scan(png_scan, preset, capsys):
    assert main(["bench", str(png_scan), "--params", str(preset), "--frames", "2", "--repeat", "1", "--render"]) == 0
    out = capsys.readouterr().out
    for word in ("slicing", "filter", "risk", "total per frame", "display images", "median ms", "yardstick"):
        assert word in out
    ratio = float(out.split("total / yardstick")[1].split()[0])
    assert ratio > 0
