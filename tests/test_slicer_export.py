"""Slicer markups export: LPS positions against a hand computation (oblique orientation,
non-square spacing), the document's keys, and refusals."""

import json
import math

import numpy as np
import pytest

from utmr.labeler.slicer_export import SlicerExportError, export_markups, markups_document, pixel_to_lps
from utmr.points import empty_points_for_scan
from utmr.scan import FrameGeometry, Scan


def oblique_geometry():
    """A slice rotated 30 degrees about the patient's L axis (rows tilt towards S)."""
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    row_dir = (1.0, 0.0, 0.0)  # increasing column index: towards patient left
    col_dir = (0.0, c, -s)  # increasing row index: posterior and inferior
    return FrameGeometry(position=(-100.0, 50.0, 20.0), orientation=row_dir + col_dir)


def test_one_point_against_a_hand_computation():
    geo = oblique_geometry()
    spacing = (0.5, 2.0)  # (row spacing, column spacing) in mm: non-square
    x, y = 10.0, 4.0  # column 10, row 4
    # Hand computation: along the row (column index) 10 px x 2.0 mm = 20 mm in +L;
    # along the column (row index) 4 px x 0.5 mm = 2 mm along (0, cos30, -sin30).
    expected = (-100.0 + 20.0, 50.0 + 2.0 * math.cos(math.radians(30)), 20.0 - 2.0 * math.sin(math.radians(30)))
    assert expected == pytest.approx((-80.0, 51.7320508, 19.0))
    got = pixel_to_lps([[x, y]], position=geo.position, orientation=geo.orientation, spacing_mm=spacing)
    assert got.shape == (1, 3)
    assert got[0] == pytest.approx(expected, abs=1e-9)


def test_top_left_pixel_centre_is_image_position_patient():
    geo = oblique_geometry()
    got = pixel_to_lps([[0.0, 0.0]], position=geo.position, orientation=geo.orientation, spacing_mm=(0.5, 2.0))
    assert got[0] == pytest.approx(geo.position)


def make_scan(geometry):
    frames = np.zeros((3, 20, 30), np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(0.5, 2.0), name="obl", geometry=geometry, sources=["a", "b", "c"])


def test_export_writes_slicer_markups(tmp_path):
    geo = oblique_geometry()
    scan = make_scan([geo, geo, geo])
    points = empty_points_for_scan(scan, "truth")
    points.frames[0].points = np.array([[10.0, 4.0], [0.0, 0.0]])
    points.frames[0].status = None
    points.frames[0].extra["origin"] = ["hand", "edited"]
    points.frames[1].status = None  # checked, empty
    points.frames[2].points = np.array([[5.0, 5.0]])  # still unlabelled: not truth
    path = export_markups(points, scan, tmp_path / "truth.mrk.json")
    doc = json.loads(path.read_text())
    assert doc["@schema"].endswith("markups-schema-v1.0.3.json#")
    (markup,) = doc["markups"]
    assert markup["type"] == "Fiducial" and markup["coordinateSystem"] == "LPS"
    assert markup["coordinateUnits"] == "mm"
    cps = markup["controlPoints"]
    assert [cp["label"] for cp in cps] == ["F0-1", "F0-2"]
    assert all(cp["positionStatus"] == "defined" for cp in cps)
    assert cps[0]["position"] == pytest.approx([-80.0, 51.7320508, 19.0])
    assert "edited" in cps[1]["description"] and "(a)" in cps[1]["description"]
    with pytest.raises(Exception, match="already exists"):
        export_markups(points, scan, path)
    only = markups_document(points, scan.geometry, spacing_mm=scan.pixel_spacing_mm, frames=[0])
    assert len(only["markups"][0]["controlPoints"]) == 2


def test_export_refuses_scans_without_geometry_and_empty_labels(tmp_path):
    scan = make_scan(None)
    points = empty_points_for_scan(scan, "truth")
    points.frames[0].points = np.array([[1.0, 1.0]])
    points.frames[0].status = None
    with pytest.raises(SlicerExportError, match="no patient geometry.*PNG folder"):
        export_markups(points, scan, tmp_path / "x.mrk.json")
    geo = oblique_geometry()
    partial = make_scan([geo, None, geo])
    points_b = empty_points_for_scan(partial, "truth")
    points_b.frames[1].points = np.array([[1.0, 1.0]])
    points_b.frames[1].status = None
    with pytest.raises(SlicerExportError, match=r"frame 1 \(b\): no ImagePositionPatient"):
        export_markups(points_b, partial, tmp_path / "y.mrk.json")
    with pytest.raises(SlicerExportError, match="no labelled points"):
        export_markups(empty_points_for_scan(partial, "truth"), partial, tmp_path / "z.mrk.json")
    assert not list(tmp_path.iterdir())


def test_export_on_the_real_series_uses_its_geometry(kcl_series, tmp_path):
    from utmr.scan import read_scan

    scan = read_scan(kcl_series)
    points = empty_points_for_scan(scan, "truth")
    points.frames[0].points = np.array([[160.0, 200.0]])
    points.frames[0].status = None
    doc = json.loads(export_markups(points, scan, tmp_path / "kcl.mrk.json").read_text())
    geo = scan.geometry[0]
    row_spacing, col_spacing = scan.pixel_spacing_mm
    expected = np.array(geo.position) + 160.0 * col_spacing * np.array(geo.orientation[:3]) + 200.0 * row_spacing * np.array(geo.orientation[3:])
    assert doc["markups"][0]["controlPoints"][0]["position"] == pytest.approx(expected.tolist())


def test_label_command_exports_without_opening_a_window(kcl_series, tmp_path, capsys):
    from utmr.cli import main
    from utmr.points import save_points
    from utmr.scan import read_scan

    scan = read_scan(kcl_series)
    points = empty_points_for_scan(scan, "truth")
    points.frames[3].points = np.array([[100.0, 120.0]])
    points.frames[3].status = None
    truth = save_points(points, tmp_path / "truth.json")
    out = tmp_path / "truth.mrk.json"
    assert main(["label", str(kcl_series), str(truth), "--export-slicer", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert [cp["label"] for cp in doc["markups"][0]["controlPoints"]] == ["F3-1"]
    assert main(["label", str(kcl_series), str(truth), "--export-slicer", str(out)]) == 1
    assert "already exists" in capsys.readouterr().err
    assert main(["label", str(kcl_series), "--export-slicer", str(out), "--force"]) == 1
    assert "needs the POINTS.json" in capsys.readouterr().err
