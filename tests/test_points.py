"""Tests for utmr.points: round trips, every refusal on load, unknown keys kept, atomic writes."""

from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import utmr.atomic
from utmr.errors import UtmrError
from utmr.points import (
    FramePoints,
    PointsFile,
    PointsFileError,
    check_matches_scan,
    empty_points_for_scan,
    load_points,
    points_from_dict,
    points_to_dict,
    save_points,
)

EXAMPLE = {
    "format": "utmr.points",
    "version": 1,
    "kind": "truth",
    "scan": "any identifier of the scan",
    "image_size": [192, 132],
    "pixel_spacing_mm": [1.25, 1.25],
    "frames": [
        {"frame": 0, "source": "IM_0011", "points": [[101.25, 40.5], [104.0, 57.75]]},
        {"frame": 1, "source": "IM_0012", "points": []},
        {"frame": 2, "source": "IM_0013", "points": [], "status": "unlabelled"},
        {"frame": 3, "source": "IM_0014", "points": [[0.1, 0.2], [1e-9, 131.999999], [3, 4]]},
    ],
}


def write_doc(path: Path, doc) -> Path:
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_load_example(tmp_path):
    pts = load_points(write_doc(tmp_path / "truth.json", EXAMPLE))
    assert pts.kind == "truth"
    assert pts.scan == "any identifier of the scan"
    assert pts.image_size == (192, 132)
    assert pts.pixel_spacing_mm == (1.25, 1.25)
    assert pts.n_frames == 4
    assert pts.frames[0].points.dtype == np.float64
    np.testing.assert_array_equal(pts.frames[0].points, [[101.25, 40.5], [104.0, 57.75]])
    assert pts.frames[1].points.shape == (0, 2)
    assert pts.frames[1].status is None and pts.frames[1].labelled
    assert pts.frames[2].status == "unlabelled" and not pts.frames[2].labelled
    assert pts.frames[3].source == "IM_0014"
    assert pts.extra == {} and pts.frames[0].extra == {}


def test_round_trip_is_exact(tmp_path):
    first = load_points(write_doc(tmp_path / "a.json", EXAMPLE))
    save_points(first, tmp_path / "b.json")
    second = load_points(tmp_path / "b.json")
    assert second == first
    # Floats survive bit for bit.
    assert second.frames[3].points[1, 1] == 131.999999
    assert second.frames[3].points[1, 0] == 1e-9
    # Saving the re-read file produces the same bytes.
    save_points(second, tmp_path / "c.json")
    assert (tmp_path / "b.json").read_bytes() == (tmp_path / "c.json").read_bytes()
    # The document written is the example, with integers written as floats.
    expected = copy.deepcopy(EXAMPLE)
    expected["frames"][3]["points"][2] = [3.0, 4.0]
    assert json.loads((tmp_path / "b.json").read_text()) == expected


def test_dict_round_trip_and_equality_detects_changes():
    pts = points_from_dict(EXAMPLE)
    assert points_from_dict(points_to_dict(pts)) == pts
    changed = points_from_dict(points_to_dict(pts))
    changed.frames[0].points[0, 0] += 1e-12
    assert changed != pts
    changed = points_from_dict(points_to_dict(pts))
    changed.frames[1].extra["tip"] = [1.0, 2.0]
    assert changed != pts


def test_unknown_keys_are_kept(tmp_path):
    doc = copy.deepcopy(EXAMPLE)
    doc["kind"] = "detections"
    doc["frames"][2].pop("status")
    doc["params"] = {"threshold": 0.7, "nested": [1, 2, {"a": None}]}
    doc["frames"][0]["tip"] = [101.25, 40.5]
    doc["frames"][0]["spline"] = [[1.0, 2.0], [3.0, 4.0]]
    doc["frames"][0]["tip_angle_deg"] = 12.5
    doc["frames"][1]["seconds"] = 0.002
    pts = load_points(write_doc(tmp_path / "det.json", doc))
    assert pts.extra == {"params": {"threshold": 0.7, "nested": [1, 2, {"a": None}]}}
    assert pts.frames[0].extra == {
        "tip": [101.25, 40.5],
        "spline": [[1.0, 2.0], [3.0, 4.0]],
        "tip_angle_deg": 12.5,
    }
    save_points(pts, tmp_path / "out.json")
    written = json.loads((tmp_path / "out.json").read_text())
    assert written["params"] == doc["params"]
    assert written["frames"][0]["tip_angle_deg"] == 12.5
    assert written["frames"][1]["seconds"] == 0.002
    assert written["frames"][0]["spline"] == [[1.0, 2.0], [3.0, 4.0]]


def test_numpy_extras_are_written_as_lists(tmp_path):
    pts = points_from_dict(EXAMPLE)
    pts.frames[0].extra["spline"] = np.array([[1.0, 2.0], [3.5, 4.5]])
    pts.frames[0].extra["seconds"] = np.float32(0.5)
    save_points(pts, tmp_path / "x.json")
    back = load_points(tmp_path / "x.json")
    assert back.frames[0].extra == {"spline": [[1.0, 2.0], [3.5, 4.5]], "seconds": 0.5}


def _set(doc, path, value):
    target = doc
    for key in path[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value


_DELETE = object()

REFUSALS = [
    # (change, text that must appear in the message)
    ((("format",), "other.thing"), "format: expected 'utmr.points'"),
    ((("format",), _DELETE), "format: missing"),
    ((("version",), 2), "version: unknown version 2"),
    ((("version",), "1"), "version: unknown version"),
    ((("version",), True), "version: unknown version"),
    ((("version",), _DELETE), "version: unknown version"),
    ((("kind",), "labels"), "kind: expected 'truth' or 'detections'"),
    ((("kind",), _DELETE), "kind:"),
    ((("scan",), 12), "scan: expected a string"),
    ((("image_size",), [192]), "image_size: expected [width, height]"),
    ((("image_size",), [192, 132, 1]), "image_size: expected [width, height]"),
    ((("image_size",), [192.5, 132]), "image_size: expected [width, height]"),
    ((("image_size",), [0, 132]), "image_size: expected [width, height]"),
    ((("image_size",), "192x132"), "image_size: expected [width, height]"),
    ((("image_size",), _DELETE), "image_size:"),
    ((("pixel_spacing_mm",), [1.25]), "pixel_spacing_mm: expected [row, col]"),
    ((("pixel_spacing_mm",), [1.25, -1.0]), "pixel_spacing_mm: expected [row, col]"),
    ((("pixel_spacing_mm",), [1.25, "1"]), "pixel_spacing_mm: expected [row, col]"),
    ((("pixel_spacing_mm",), _DELETE), "pixel_spacing_mm:"),
    ((("frames",), {"0": []}), "frames: expected a list"),
    ((("frames",), _DELETE), "frames: expected a list"),
    ((("frames", 1), [1, 2]), "frames[1]: expected an object"),
    ((("frames", 1, "frame"), 2), "frames[1].frame: expected 1"),
    ((("frames", 1, "frame"), "1"), "frames[1].frame: expected 1"),
    ((("frames", 1, "frame"), _DELETE), "frames[1].frame: missing"),
    ((("frames", 0, "source"), 11), "frames[0].source: expected a string"),
    ((("frames", 1, "points"), _DELETE), "frames[1].points: missing"),
    ((("frames", 1, "points"), "none"), "frames[1].points: expected a list"),
    ((("frames", 3, "points", 1), [1.0]), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 3, "points", 1), [1.0, 2.0, 3.0]), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 3, "points", 1), [1.0, "2"]), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 3, "points", 1), [1.0, None]), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 3, "points", 1), [True, 2.0]), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 3, "points", 1), {"x": 1, "y": 2}), "frames[3].points[1]: expected [x, y] numbers"),
    ((("frames", 2, "status"), "done"), "frames[2].status: expected 'unlabelled'"),
    ((("frames", 3, "points", 1), [1e9, 1.0]), "frames[3].points[1]: [1e+09, 1] lies outside the 192 x 132 image"),
    ((("frames", 3, "points", 2), [-1.01, 4.0]), "frames[3].points[2]: [-1.01, 4] lies outside"),
    ((("frames", 0, "points", 0), [10.0, 132.01]), "frames[0].points[0]: [10, 132.01] lies outside"),
]


def test_points_up_to_half_a_pixel_beyond_the_edge_pixels_are_kept(tmp_path):
    doc = copy.deepcopy(EXAMPLE)
    doc["frames"][3]["points"] = [[-1.0, -1.0], [192.0, 132.0], [-0.5, 131.5]]
    assert load_points(write_doc(tmp_path / "truth.json", doc)).frames[3].points.tolist() == [
        [-1.0, -1.0], [192.0, 132.0], [-0.5, 131.5]]


@pytest.mark.parametrize("change, message", REFUSALS)
def test_each_refusal_names_file_and_field(tmp_path, change, message):
    doc = copy.deepcopy(EXAMPLE)
    _set(doc, *change)
    path = write_doc(tmp_path / "truth.json", doc)
    with pytest.raises(PointsFileError) as caught:
        load_points(path)
    text = str(caught.value)
    assert text.startswith(f"{path}: ")
    assert message in text
    assert "\n" not in text


def test_overflowing_number_is_refused(tmp_path):
    path = tmp_path / "truth.json"
    path.write_text(json.dumps(EXAMPLE).replace("40.5", "1e400"))
    with pytest.raises(PointsFileError, match=r"truth\.json: frames\[0\]\.points\[0\]: expected \[x, y\] numbers"):
        load_points(path)


def test_swapped_frames_are_refused(tmp_path):
    doc = copy.deepcopy(EXAMPLE)
    doc["frames"][0], doc["frames"][1] = doc["frames"][1], doc["frames"][0]
    with pytest.raises(PointsFileError, match=r"frames\[0\]\.frame: expected 0 .*found 1"):
        load_points(write_doc(tmp_path / "t.json", doc))


def test_unlabelled_status_only_in_truth(tmp_path):
    doc = copy.deepcopy(EXAMPLE)
    doc["kind"] = "detections"
    with pytest.raises(PointsFileError, match=r"frames\[2\]\.status: 'unlabelled' is only allowed in a truth"):
        load_points(write_doc(tmp_path / "d.json", doc))


def test_null_status_means_none(tmp_path):
    doc = copy.deepcopy(EXAMPLE)
    doc["frames"][2]["status"] = None
    assert load_points(write_doc(tmp_path / "t.json", doc)).frames[2].status is None


@pytest.mark.parametrize(
    "content, message",
    [
        (b"{not json", "not valid JSON (line 1 column 2"),
        (b"", "not valid JSON"),
        (b"\xff\xfe\x00", "not valid JSON"),
        (b"[1, 2]", "expected a JSON object at the top level"),
        (json.dumps(EXAMPLE).replace("40.5", "NaN").encode(), "not valid JSON (NaN"),
        (json.dumps(EXAMPLE).replace("40.5", "Infinity").encode(), "not valid JSON (Infinity"),
    ],
)
def test_not_json_is_refused(tmp_path, content, message):
    path = tmp_path / "truth.json"
    path.write_bytes(content)
    with pytest.raises(PointsFileError) as caught:
        load_points(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_missing_file_is_refused(tmp_path):
    with pytest.raises(PointsFileError, match="no such file"):
        load_points(tmp_path / "nothing.json")


def test_points_from_dict_names_source():
    doc = copy.deepcopy(EXAMPLE)
    doc["version"] = 7
    with pytest.raises(PointsFileError, match=r"^<memory>: version"):
        points_from_dict(doc)
    with pytest.raises(PointsFileError, match=r"^mine: version"):
        points_from_dict(doc, source="mine")


def test_save_refuses_existing_unless_force(tmp_path):
    pts = points_from_dict(EXAMPLE)
    path = save_points(pts, tmp_path / "t.json")
    assert path == tmp_path / "t.json"
    with pytest.raises(UtmrError, match="already exists"):
        save_points(pts, path)
    pts.frames[1].points = np.array([[5.0, 6.0]])
    save_points(pts, path, force=True)
    np.testing.assert_array_equal(load_points(path).frames[1].points, [[5.0, 6.0]])


def test_save_refuses_invalid_document_and_keeps_old_file(tmp_path):
    path = save_points(points_from_dict(EXAMPLE), tmp_path / "t.json")
    before = path.read_bytes()
    bad = points_from_dict(EXAMPLE)
    bad.kind = "labels"
    with pytest.raises(PointsFileError, match=r"t\.json: kind"):
        save_points(bad, path, force=True)
    bad = points_from_dict(EXAMPLE)
    bad.frames[3].points[0, 0] = np.nan
    with pytest.raises(PointsFileError, match=r"frames\[3\]\.points\[0\]"):
        save_points(bad, path, force=True)
    bad = points_from_dict(EXAMPLE)
    bad.frames[0].extra["wall_distance_mm"] = [1.0, float("nan")]
    with pytest.raises(PointsFileError, match=r"frames\[0\]\.wall_distance_mm\[1\]: NaN"):
        save_points(bad, path, force=True)
    bad = points_from_dict(EXAMPLE)
    bad.frames[0].points = np.array([1.0, 2.0, 3.0])
    with pytest.raises(PointsFileError, match=r"frames\[0\]\.points"):
        save_points(bad, path, force=True)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]


def test_atomic_write_leaves_old_file_when_write_fails(tmp_path, monkeypatch):
    path = save_points(points_from_dict(EXAMPLE), tmp_path / "t.json")
    before = path.read_bytes()
    changed = points_from_dict(EXAMPLE)
    changed.frames[1].points = np.array([[9.0, 9.0]])

    def broken_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(utmr.atomic.os, "fsync", broken_fsync)
    with pytest.raises(UtmrError, match="t.json: cannot write it .No space left on device."):
        save_points(changed, path, force=True)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]


def test_frame_points_coerces_points():
    frame = FramePoints(frame=0, source="a", points=[])
    assert frame.points.shape == (0, 2) and frame.points.dtype == np.float64
    frame = FramePoints(frame=0, source="a", points=[[1, 2]])
    assert frame.points.dtype == np.float64


@dataclass
class FakeScan:
    name: str = "fake"
    image_size: tuple = (192, 132)
    pixel_spacing_mm: tuple = (1.25, 0.9)
    sources: list = field(default_factory=lambda: ["IM_1", "IM_2", "multi.dcm#2"])

    @property
    def n_frames(self) -> int:
        return len(self.sources)


def test_empty_points_for_scan(tmp_path):
    scan = FakeScan()
    truth = empty_points_for_scan(scan, "truth")
    assert truth.kind == "truth" and truth.scan == "fake"
    assert truth.image_size == (192, 132) and truth.pixel_spacing_mm == (1.25, 0.9)
    assert [f.frame for f in truth.frames] == [0, 1, 2]
    assert [f.source for f in truth.frames] == ["IM_1", "IM_2", "multi.dcm#2"]
    assert all(f.status == "unlabelled" and f.points.shape == (0, 2) for f in truth.frames)
    detections = empty_points_for_scan(scan, "detections")
    assert all(f.status is None for f in detections.frames)
    save_points(truth, tmp_path / "t.json")
    assert load_points(tmp_path / "t.json") == truth
    check_matches_scan(truth, scan)
    with pytest.raises(PointsFileError, match="kind"):
        empty_points_for_scan(scan, "labels")


def test_check_matches_scan_names_each_mismatch():
    scan = FakeScan()
    pts = empty_points_for_scan(scan, "truth")
    check_matches_scan(pts, FakeScan(pixel_spacing_mm=(1.25 + 1e-9, 0.9)))
    with pytest.raises(PointsFileError) as caught:
        check_matches_scan(pts, FakeScan(image_size=(132, 192)), path="truth.json")
    assert str(caught.value).startswith("truth.json: ")
    assert "image_size [192, 132] but the scan is [132, 192]" in str(caught.value)
    with pytest.raises(PointsFileError, match=r"pixel_spacing_mm \[1.25, 0.9\] but the scan has \[0.9, 1.25\]"):
        check_matches_scan(pts, FakeScan(pixel_spacing_mm=(0.9, 1.25)))
    with pytest.raises(PointsFileError, match="3 frames but the scan has 2"):
        check_matches_scan(pts, FakeScan(sources=["a", "b"]))
    with pytest.raises(PointsFileError) as caught:
        check_matches_scan(pts, FakeScan(image_size=(1, 1), sources=["a"]))
    assert "image_size" in str(caught.value) and "3 frames but the scan has 1" in str(caught.value)


def test_points_file_not_written_with_stray_temporaries_on_success(tmp_path):
    save_points(points_from_dict(EXAMPLE), tmp_path / "sub" / "t.json")
    assert os.listdir(tmp_path / "sub") == ["t.json"]


def test_empty_points_for_a_real_scan_object(tmp_path):
    scan_module = pytest.importorskip("utmr.scan")
    scan = scan_module.Scan.from_arrays(
        np.zeros((3, 48, 64), dtype=np.float32), pixel_spacing_mm=(0.5, 0.25), name="arrays"
    )
    pts = empty_points_for_scan(scan, "detections")
    assert pts.image_size == (64, 48) and pts.pixel_spacing_mm == (0.5, 0.25)
    assert [f.source for f in pts.frames] == list(scan.sources) and pts.scan == "arrays"
    check_matches_scan(pts, scan)
    taller = scan_module.Scan.from_arrays(np.zeros((3, 64, 48), dtype=np.float32), pixel_spacing_mm=(0.5, 0.25))
    with pytest.raises(PointsFileError, match=r"image_size \[64, 48\] but the scan is \[48, 64\]"):
        check_matches_scan(pts, taller, path="det.json")


def test_truth_template_for_the_real_series(kcl_series, tmp_path):
    from utmr.scan import read_scan

    scan = read_scan(kcl_series)
    truth = empty_points_for_scan(scan, "truth")
    assert truth.n_frames == 100 and truth.image_size == (320, 320)
    assert truth.pixel_spacing_mm == (0.9375, 0.9375)
    assert truth.frames[0].source == "IM_0011" and truth.frames[99].source == "IM_0110"
    path = save_points(truth, tmp_path / "truth.json")
    check_matches_scan(load_points(path), scan, path=path)


def test_points_file_built_by_hand_round_trips(tmp_path):
    pts = PointsFile(
        kind="detections",
        scan="s",
        image_size=(10, 20),
        pixel_spacing_mm=(0.5, 0.75),
        frames=[FramePoints(0, "a", [[1.5, 2.25]], extra={"seconds": 0.01}), FramePoints(1, "b", [])],
        extra={"params": {"k": 1}},
    )
    doc = points_to_dict(pts)
    assert doc["image_size"] == [10, 20] and doc["pixel_spacing_mm"] == [0.5, 0.75]
    assert doc["frames"][0] == {"frame": 0, "source": "a", "points": [[1.5, 2.25]], "seconds": 0.01}
    assert doc["params"] == {"k": 1} and "status" not in doc["frames"][1]
    assert load_points(save_points(pts, tmp_path / "d.json")) == pts
