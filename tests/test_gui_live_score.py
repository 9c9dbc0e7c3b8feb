"""The live score: scoring one frame and a whole scan against truth, latest-wins background runs,
the marks for the overlay and the panel's numbers."""

import threading

import numpy as np
import pytest
from PyQt5.QtWidgets import QHBoxLayout, QWidget

from utmr.compare import score_run
from utmr.gui.image_view import ImageView
from utmr.gui.live_score import (
    STATUS_LAYER,
    LiveScore,
    LiveScorePanel,
    PointStatus,
    draw_point_status,
    mm_text,
    percent_text,
    result_points,
)
from utmr.pipeline import Chain, Params, detect_scan
from utmr.points import FramePoints, PointsFile, save_points
from utmr.scan import Scan, Window

SPACING = (1.0, 0.5)  # row, col mm per pixel: dx counts half, dy in full
TRUTH_XY = np.array([[10.0, 10.0], [20.0, 20.0], [30.0, 30.0]])
# first: dx 0.4 px = 0.2 mm; second: dy 1 px = 1.0 mm; third: a stray far from any truth point
MARKERS_XY = np.array([[10.4, 10.0], [20.0, 21.0], [50.0, 50.0]])


def _truth(n_frames=3, unlabelled=(), size=(64, 48), spacing=SPACING):
    frames = [FramePoints(i, f"f{i}", TRUTH_XY, status="unlabelled" if i in unlabelled else None)
              for i in range(n_frames)]
    return PointsFile("truth", "test", size, spacing, frames)


def _detections(xy_per_frame, truth):
    frames = [FramePoints(i, f"f{i}", xy) for i, xy in enumerate(xy_per_frame)]
    return PointsFile("detections", truth.scan, truth.image_size, truth.pixel_spacing_mm, frames)


def _scan(n_frames=3, size=(64, 48), spacing=SPACING):
    width, height = size
    frames = np.random.default_rng(0).normal(100, 10, (n_frames, height, width))
    return Scan.from_arrays(frames, pixel_spacing_mm=spacing, name="test")


# ---------------------------------------------------------------------------------------------
# Without Qt


def test_frame_score_known_answer():
    live = LiveScore(_truth())
    score = live.frame_score(1, MARKERS_XY)
    assert (score.n_correct, score.n_missed, score.n_incorrect) == (2, 1, 1)
    assert score.recall == pytest.approx(2 / 3)
    assert score.precision == pytest.approx(2 / 3)
    assert score.mean_error_mm == pytest.approx((0.2 + 1.0) / 2)
    assert score.frame == 1


def test_point_status_sorts_points():
    status = LiveScore(_truth()).point_status(0, MARKERS_XY)
    np.testing.assert_allclose(status.correct_truth_xy, TRUTH_XY[:2])
    np.testing.assert_allclose(status.correct_detection_xy, MARKERS_XY[:2])
    np.testing.assert_allclose(status.error_mm, [0.2, 1.0])
    np.testing.assert_allclose(status.missed_xy, [[30.0, 30.0]])
    np.testing.assert_allclose(status.incorrect_xy, [[50.0, 50.0]])


def test_cutoff_and_empty_frames():
    tight = LiveScore(_truth(), cutoff_mm=0.5)
    status = tight.point_status(0, MARKERS_XY)
    assert len(status.correct_detection_xy) == 1 and len(status.incorrect_xy) == 2
    nothing = tight.point_status(0, np.zeros((0, 2)))
    assert nothing.missed_xy.shape == (3, 2) and nothing.incorrect_xy.shape == (0, 2)


def test_unlabelled_frame_has_no_score():
    live = LiveScore(_truth(unlabelled=(1,)))
    assert live.frame_score(1, MARKERS_XY) is None
    assert live.point_status(1, MARKERS_XY) is None
    assert live.frame_score(5, MARKERS_XY) is None
    assert live.frame_score(0, MARKERS_XY) is not None


def test_run_score_is_score_run():
    truth = _truth()
    detections = _detections([MARKERS_XY, MARKERS_XY[:1], np.zeros((0, 2))], truth)
    ours = LiveScore(truth, cutoff_mm=2.0, method="greedy").run_score(detections)
    theirs = score_run(truth, detections, cutoff_mm=2.0, method="greedy")
    assert ours.totals == theirs.totals
    assert ours.error == theirs.error


def test_detections_file_is_not_truth():
    truth = _truth()
    with pytest.raises(Exception, match="truth"):
        LiveScore(_detections([MARKERS_XY] * 3, truth))


def test_text_helpers():
    assert percent_text(2 / 3) == "66.7 %"
    assert percent_text(float("nan")) == "—"
    assert mm_text(0.6) == "0.60 mm"
    assert mm_text(float("nan")) == "—"


# ---------------------------------------------------------------------------------------------
# Overlay marks


def test_draw_point_status_layers(qtbot):
    view = ImageView()
    qtbot.addWidget(view)
    view.set_image(np.zeros((48, 64), np.uint8))
    status = LiveScore(_truth()).point_status(0, MARKERS_XY)
    draw_point_status(view, status)
    # two pair lines, two correct circles, one missed ring, one incorrect cross
    assert len(view.layer_items(STATUS_LAYER)) == 6
    draw_point_status(view, status, pairs=False)
    assert len(view.layer_items(STATUS_LAYER)) == 4
    draw_point_status(view, None)
    assert view.layer_items(STATUS_LAYER) == []


# ---------------------------------------------------------------------------------------------
# The panel


class FakeDetector:
    """Detections chosen by the params "key"; ``block`` holds the run of one key until released."""

    def __init__(self, truth, results, block=None):
        self.truth = truth
        self.results = results
        self.block = block
        self.release = threading.Event()
        self.started = []
        self.calls = []

    def __call__(self, scan, params, *, progress=None, cancel=None):
        self.started.append(params)
        if params == self.block:
            assert self.release.wait(10)
        if progress is not None:
            progress(scan.n_frames, scan.n_frames)
        self.calls.append(params)
        return _detections(self.results[params], self.truth)


def _panel(qtbot, detector, truth=None, scan=None):
    panel = LiveScorePanel(detector=detector)
    qtbot.addWidget(panel)
    panel.set_scan(scan if scan is not None else _scan())
    if truth is not None:
        assert panel.set_truth(truth)
    return panel


def test_frame_result_updates_frame_numbers(qtbot):
    truth = _truth()
    panel = _panel(qtbot, FakeDetector(truth, {}), truth)
    with qtbot.waitSignal(panel.statuses_changed) as signal:
        panel.frame_result(2, MARKERS_XY)
    status = signal.args[0]
    assert isinstance(status, PointStatus) and status.frame == 2
    np.testing.assert_allclose(status.missed_xy, [[30.0, 30.0]])
    assert panel.frameRecall.text() == "66.7 %"
    assert panel.framePrecision.text() == "66.7 %"
    assert panel.frameError.text() == "0.60 mm"
    assert "2 correct, 1 missed, 1 incorrect" in panel.frameDetail.text()
    panel.frame_result(2, TRUTH_XY)
    assert panel.frameRecall.text() == "100.0 %"
    assert panel.frameError.text() == "0.00 mm"
    panel.set_cutoff(0.5)
    assert panel.frame_score.n_correct == 3
    panel.frame_result(2, MARKERS_XY)
    assert panel.frameRecall.text() == "33.3 %"


def test_unlabelled_frame_in_panel(qtbot):
    truth = _truth(unlabelled=(1,))
    panel = _panel(qtbot, FakeDetector(truth, {}), truth)
    with qtbot.waitSignal(panel.statuses_changed) as signal:
        panel.frame_result(1, MARKERS_XY)
    assert signal.args[0] is None
    assert panel.frameRecall.text() == "—"
    assert "not labelled" in panel.frameDetail.text()


def test_truth_that_does_not_fit_the_scan_is_refused(qtbot, tmp_path):
    truth = _truth(size=(80, 48))
    path = save_points(truth, tmp_path / "other.json")
    panel = _panel(qtbot, FakeDetector(truth, {}))
    assert not panel.load_truth(path)
    assert panel.live is None
    assert "other.json" in panel.truthLabel.text() and "image_size" in panel.truthLabel.text()
    (tmp_path / "bad.json").write_text('{"format": "utmr.points", "version": 7}')
    assert not panel.load_truth(tmp_path / "bad.json")
    assert "bad.json" in panel.truthLabel.text() and "version" in panel.truthLabel.text()


def test_new_scan_drops_truth_that_does_not_fit(qtbot):
    truth = _truth()
    panel = _panel(qtbot, FakeDetector(truth, {}), truth)
    with qtbot.waitSignal(panel.truth_changed) as signal:
        panel.set_scan(_scan(n_frames=5))
    assert signal.args[0] is None and panel.live is None
    assert "frames" in panel.truthLabel.text()


def test_truth_beside_the_scan_is_found_and_another_scan_drops_it(qtbot, tmp_path):
    truth = _truth()
    save_points(truth, tmp_path / "truth.json")
    scan = _scan()
    scan.path = tmp_path
    panel = _panel(qtbot, FakeDetector(truth, {}), scan=scan)
    assert panel.live is not None and panel.live.truth.n_frames == 3
    assert "truth.json" in panel.truthLabel.text()
    panel.set_scan(scan.with_window(Window(100.0, 20.0)))  # the same series, another window
    assert panel.live is not None
    other = _scan()
    other.name = "other"
    panel.set_scan(other)  # same geometry, another series: the truth no longer applies
    assert panel.live is None


def test_params_change_runs_the_whole_scan(qtbot):
    truth = _truth()
    results = {"good": [TRUTH_XY] * 3, "half": [MARKERS_XY, TRUTH_XY, np.zeros((0, 2))]}
    panel = _panel(qtbot, FakeDetector(truth, results), truth)
    with qtbot.waitSignal(panel.scan_score_changed, check_params_cb=lambda r: r is not None, timeout=10_000):
        panel.params_changed("half")
    expected = score_run(truth, _detections(results["half"], truth))
    shown = panel.scan_result
    assert shown.params == "half"
    assert shown.score.totals == expected.totals
    assert panel.scanRecall.text() == percent_text(expected.totals.recall)
    assert panel.scanPrecision.text() == percent_text(expected.totals.precision)
    assert panel.scanError.text() == mm_text(expected.error.mean_mm)
    assert expected.totals.recall == pytest.approx(5 / 9)


def test_truth_loaded_after_params_starts_a_run(qtbot):
    truth = _truth()
    panel = _panel(qtbot, FakeDetector(truth, {"good": [TRUTH_XY] * 3}))
    panel.params_changed("good")
    assert not panel.busy()
    with qtbot.waitSignal(panel.scan_score_changed, check_params_cb=lambda r: r is not None, timeout=10_000):
        panel.set_truth(truth)
    assert panel.scanRecall.text() == "100.0 %"


def test_latest_wins_while_a_run_is_going(qtbot):
    truth = _truth()
    results = {"p1": [TRUTH_XY] * 3, "p2": [TRUTH_XY[:1]] * 3, "p3": [TRUTH_XY[:2]] * 3}
    detector = FakeDetector(truth, results, block="p1")
    panel = _panel(qtbot, detector, truth)
    shown = []
    panel.scan_score_changed.connect(lambda r: shown.append(None if r is None else r.params))
    panel.params_changed("p1")
    qtbot.waitUntil(lambda: detector.started == ["p1"], timeout=10_000)
    panel.params_changed("p2")
    panel.params_changed("p3")
    detector.release.set()
    qtbot.waitUntil(lambda: not panel.busy(), timeout=10_000)
    # p1 ran (then was cancelled), p2 was replaced before it started, only p3 is shown
    assert detector.calls == ["p1", "p3"]
    assert [s for s in shown if s is not None] == ["p3"]
    assert panel.scan_result.params == "p3"
    assert panel.scanRecall.text() == "66.7 %"


def test_late_result_of_an_older_request_is_dropped(qtbot):
    truth = _truth()
    results = {"p1": [TRUTH_XY] * 3, "p2": [TRUTH_XY[:1]] * 3}
    detector = FakeDetector(truth, results)
    panel = _panel(qtbot, detector, truth)
    shown = []
    panel.scan_score_changed.connect(lambda r: shown.append(None if r is None else r.params))
    panel.params_changed("p1")
    assert panel.wait()  # p1 has finished; its result waits in the event queue
    panel.params_changed("p2")
    qtbot.waitUntil(lambda: not panel.busy(), timeout=10_000)
    assert detector.calls == ["p1", "p2"]
    assert panel.dropped == 1
    assert [s for s in shown if s is not None] == ["p2"]
    assert panel.scanRecall.text() == "33.3 %"


def test_real_chain_on_the_phantom(qtbot, screenshot_dir):
    phantom = pytest.importorskip("utmr.phantom").generate_phantom("good_contrast", n_frames=6)
    scan, truth = phantom.to_scan(), phantom.truth_points()
    params = Params.defaults()
    expected = score_run(truth, detect_scan(scan, params), label="live")

    host = QWidget()
    qtbot.addWidget(host)
    layout = QHBoxLayout(host)
    view = ImageView()
    panel = LiveScorePanel()
    layout.addWidget(view, 1)
    layout.addWidget(panel)
    panel.statuses_changed.connect(lambda status: draw_point_status(view, status))
    panel.set_scan(scan)
    assert panel.set_truth(truth)
    with qtbot.waitSignal(panel.scan_score_changed, check_params_cb=lambda r: r is not None, timeout=30_000):
        panel.params_changed(params)
    assert panel.scan_result.score.totals == expected.totals
    assert panel.scanRecall.text() == percent_text(expected.totals.recall)
    assert panel.scanError.text() == mm_text(expected.error.mean_mm)

    frame = 2
    result = Chain(params).run(scan.display(frame), spacing_mm=scan.pixel_spacing_mm, frame_index=frame)
    markers = result_points(result)
    np.testing.assert_array_equal(markers, panel.scan_result.detections.frames[frame].points)
    panel.frame_result(frame, markers)
    own = expected.frames[frame]
    assert panel.frameRecall.text() == percent_text(own.recall)
    assert panel.framePrecision.text() == percent_text(own.precision)
    assert len(view.layer_items(STATUS_LAYER)) > 0

    view.set_image(scan.display(frame))
    host.resize(900, 520)
    host.show()
    qtbot.waitExposed(host)
    view.fit_to_window()
    host.grab().save(str(screenshot_dir / "live_score.png"))


def test_progress_bar_counts_the_scans_frames_and_is_blank_when_idle(qtbot):
    truth = _truth(n_frames=3)
    panel = LiveScorePanel(detector=FakeDetector(truth, {"good": [TRUTH_XY] * 3}))
    qtbot.addWidget(panel)
    panel.show()
    bar = panel.progressBar
    assert not bar.isTextVisible() and bar.value() == 0  # nothing runs: no "0/100"
    panel.set_scan(_scan(n_frames=3))
    panel.params_changed("good")
    assert not bar.isVisible()  # no truth: nothing will ever run
    with qtbot.waitSignal(panel.scan_score_changed, check_params_cb=lambda r: r is not None, timeout=10_000):
        panel.set_truth(truth)
    assert bar.isVisible() and bar.isTextVisible()
    assert bar.text() == "3/3 frames scored" and bar.maximum() == 3
    panel.set_cutoff(2.0)  # rescored at once: still the whole scan
    assert bar.text() == "3/3 frames scored"
    panel.clear_truth()
    assert not bar.isVisible() and not bar.isTextVisible() and bar.value() == 0


def test_truth_that_comes_with_the_scan_is_scored_at_once(qtbot):
    truth = _truth()
    panel = LiveScorePanel(detector=FakeDetector(truth, {"good": [TRUTH_XY] * 3}))
    qtbot.addWidget(panel)
    panel.params_changed("good")
    with qtbot.waitSignal(panel.scan_score_changed, check_params_cb=lambda r: r is not None, timeout=10_000):
        panel.set_scan(_scan(), truth, "the phantom's own truth")
    assert panel.truthLabel.text() == "truth: the phantom's own truth (3/3 frames labelled, 9 points)"
    assert panel.scanRecall.text() == "100.0 %"
    panel.frame_result(0, MARKERS_XY)
    assert panel.frameRecall.text() == "66.7 %"
    other = _scan()
    other.name = "other"
    panel.set_scan(other)  # another scan without its own truth: the phantom's no longer applies
    assert panel.live is None and "No truth file" in panel.truthLabel.text()
