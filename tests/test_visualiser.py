"""The label visualiser: matched / missed / false colouring with the comparison's matching,
unlabelled frames, the position plot, playback and keys; a screenshot on the phantom."""

import numpy as np
import pytest
from PyQt5.QtCore import QPointF, Qt
from PyQt5.QtTest import QTest
from PyQt5.QtWidgets import QApplication

from utmr.errors import UtmrError
from utmr.labeler.visualiser import (
    COLORS,
    DETECTION,
    FALSE,
    MATCHED,
    MISSED,
    TRUTH,
    UNSCORED,
    VisualiserWidget,
    classify_frames,
)
from utmr.points import empty_points_for_scan
from utmr.scan import Scan


def make_scan(n=6):
    frames = np.random.default_rng(2).uniform(0, 100, (n, 80, 120)).astype(np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(1.0, 0.5), name="vis", frame_interval_s=0.1)


def make_points(scan):
    truth = empty_points_for_scan(scan, "truth")
    detections = empty_points_for_scan(scan, "detections")
    for i in range(scan.n_frames - 1):
        truth.frames[i].status = None
        truth.frames[i].points = np.array([[20.0 + i, 30.0], [60.0, 40.0 + i]])
        # first truth point found 1 px to the right (0.5 mm); second missed; one false far away
        detections.frames[i].points = np.array([[21.0 + i, 30.0], [100.0, 70.0]])
    last = scan.n_frames - 1
    truth.frames[last].points = np.array([[5.0, 5.0]])  # unlabelled frame: not scored
    detections.frames[last].points = np.array([[5.0, 5.0]])
    return truth, detections


def test_classify_frames_uses_the_comparison_matching_in_mm():
    scan = make_scan()
    truth, detections = make_points(scan)
    marks = classify_frames(truth, detections, spacing_mm=scan.pixel_spacing_mm, cutoff_mm=5.0)
    assert marks[0].truth_status == (MATCHED, MISSED)
    assert marks[0].detection_status == (MATCHED, FALSE)
    assert marks[0].pairs == ((0, 0),)
    assert marks[-1].truth_status == (UNSCORED,) and not marks[-1].labelled
    # x offsets are in column spacing (0.5 mm): a cut-off of 0.4 mm rejects the 1 px pair
    strict = classify_frames(truth, detections, spacing_mm=scan.pixel_spacing_mm, cutoff_mm=0.4)
    assert strict[0].truth_status == (MISSED, MISSED) and strict[0].detection_status == (FALSE, FALSE)
    only_truth = classify_frames(truth, None, spacing_mm=(1, 1))
    assert only_truth[0].truth_status == (TRUTH, TRUTH) and only_truth[0].detection_status == ()
    only_det = classify_frames(None, detections, spacing_mm=(1, 1))
    assert only_det[0].detection_status == (DETECTION, DETECTION)


@pytest.fixture
def vis(qtbot):
    widget = VisualiserWidget()
    qtbot.addWidget(widget)
    widget.resize(1000, 800)
    widget.show()
    qtbot.waitExposed(widget)
    scan = make_scan()
    widget.set_scan(scan)
    truth, detections = make_points(scan)
    widget.set_truth(truth)
    widget.set_detections(detections)
    return widget


def item_colors(view, layer):
    return sorted(tuple(item.pen().color().getRgb()[:3]) for item in view.layer_items(layer))


def test_frame_points_are_drawn_in_their_match_colours(vis):
    view = vis.view
    assert item_colors(view, "truth") == sorted([COLORS[MATCHED], COLORS[MISSED]])
    assert item_colors(view, "detections") == sorted([COLORS[MATCHED], COLORS[FALSE]])
    assert len(view.layer_items("pairs")) == 1
    assert "1 matched, 1 missed, 1 false" in vis.frameInfoLabel.text()
    assert "5 matched, 5 missed, 5 false (1 unlabelled frame skipped)" in vis.filesLabel.text()
    vis.go_to(5)
    assert "not labelled" in vis.frameInfoLabel.text()
    assert item_colors(view, "truth") == [COLORS[UNSCORED]]
    vis.cutoffSpin.setValue(0.4)
    vis.go_to(0)
    assert item_colors(view, "truth") == [COLORS[MISSED]] * 2


def test_plot_holds_every_point_and_clicking_it_seeks(vis, qtbot):
    scatters = [item for item in vis.x_plot.items if item.__class__.__name__ == "ScatterPlotItem"]
    assert sum(len(s.data) for s in scatters) == 5 * 2 + 1 + 5 * 2 + 1
    regions = [item for item in vis.x_plot.items if item.__class__.__name__ == "LinearRegionItem"]
    assert len(regions) == 1 and regions[0].getRegion() == (4.5, 5.5)
    QApplication.processEvents()
    scene_pos = vis.x_plot.getViewBox().mapViewToScene(QPointF(3.0, 40.0))
    widget_pos = vis.plot.mapFromScene(scene_pos)
    QTest.mouseClick(vis.plot.viewport(), Qt.LeftButton, Qt.NoModifier, widget_pos)
    qtbot.waitUntil(lambda: vis.frame == 3, timeout=2000)
    assert vis.frame_lines[0].value() == 3


def test_playback_loops_and_keys_step(vis, qtbot):
    vis.fpsSpin.setValue(60.0)
    vis.go_to(4)
    QTest.keyClick(vis.view, Qt.Key_Space)
    assert vis.is_playing()
    qtbot.waitUntil(lambda: vis.frame == 0, timeout=5000)  # 4 -> 5 -> loops to 0
    QTest.keyClick(vis.view, Qt.Key_Space)
    assert not vis.is_playing()
    vis.go_to(2)
    QTest.keyClick(vis.view, Qt.Key_Right)
    assert vis.frame == 3 and vis.frameSlider.value() == 3
    QTest.keyClick(vis.view, Qt.Key_Left)
    QTest.keyClick(vis.view, Qt.Key_End)
    assert vis.frame == 5
    vis.loopCheck.setChecked(False)
    vis.play()
    qtbot.waitUntil(lambda: not vis.is_playing(), timeout=5000)
    assert vis.frame == 5


def test_mismatched_files_are_refused(vis):
    other = Scan.from_arrays(np.zeros((6, 80, 121), np.float32), name="other")
    with pytest.raises(UtmrError, match="image_size"):
        vis.set_detections(empty_points_for_scan(other, "detections"))
    with pytest.raises(UtmrError, match="not a truth file"):
        vis.set_truth(empty_points_for_scan(make_scan(), "detections"))


def test_screenshot_on_the_phantom(qtbot, screenshot_dir):
    from utmr.labeler.widget import chain_predictor, default_params
    from utmr.phantom import generate_phantom

    phantom = generate_phantom("good_contrast", seed=0, n_frames=30)
    scan = phantom.to_scan()
    truth = phantom.truth_points()
    params, _ = default_params()
    predict = chain_predictor(scan, params)
    detections = empty_points_for_scan(scan, "detections")
    for i in range(scan.n_frames):
        detections.frames[i].points = predict(i)
    truth.frames[25].status = "unlabelled"
    widget = VisualiserWidget()
    qtbot.addWidget(widget)
    widget.resize(1100, 950)
    widget.show()
    qtbot.waitExposed(widget)
    widget.set_scan(scan)
    widget.set_truth(truth)
    widget.set_detections(detections)
    widget.go_to(8)
    QApplication.processEvents()
    path = screenshot_dir / "visualiser.png"
    assert widget.grab().save(str(path))
    legend = widget.legendLabel
    for width in (1100, 800):  # the whole legend is shown, also in a narrower window
        widget.resize(width, 950)
        QApplication.processEvents()
        assert widget.width() == width and legend.geometry().right() <= legend.parentWidget().width()
        if legend.wordWrap():
            assert legend.heightForWidth(legend.width()) <= legend.height()
        else:
            assert legend.sizeHint().width() <= legend.width()
    marks = widget.marks[8]
    assert len(widget.view.layer_items("truth")) == len(marks.truth_xy)
    assert len(widget.view.layer_items("detections")) == len(marks.detection_xy)
