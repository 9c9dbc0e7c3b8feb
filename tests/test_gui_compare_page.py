"""The comparison page: the table's figures are score_run's, the plot jumps the frame viewer, the
frame viewer marks points, bad files are refused with a message, the chain runs in a worker and
the report is written."""

import json
import math
import threading
import time

import numpy as np
import pytest
from PyQt5.QtCore import QPoint, QPointF, Qt

from utmr.compare import score_run
from utmr.compare.report import run_t_tests
from utmr.gui import compare_page, dialogs
from utmr.gui.compare_page import COLUMNS, ComparePage
from utmr.gui.live_score import STATUS_LAYER
from utmr.pipeline import Cancelled
from utmr.phantom import generate_phantom
from utmr.points import FramePoints, PointsFile, points_to_dict, save_points

N_FRAMES = 8
SHIFT_PX = 0.375  # every detection of the "shifted" run sits this far right of its truth point


@pytest.fixture(scope="module")
def phantom():
    """A small phantom's scan and truth, the truth points put on a 1/64 px grid so that shifted
    copies have exactly equal errors."""
    generated = generate_phantom("good_contrast", n_frames=N_FRAMES)
    truth = generated.truth_points()
    for frame in truth.frames:
        frame.points = np.round(frame.points * 64.0) / 64.0
    return generated.to_scan(), truth


def _detections(truth, per_frame):
    frames = [FramePoints(i, f.source, per_frame(i, f.points)) for i, f in enumerate(truth.frames)]
    return PointsFile("detections", truth.scan, truth.image_size, truth.pixel_spacing_mm, frames)


def _shifted(truth):
    """Every truth point shifted right by SHIFT_PX; the first point of even frames missing;
    a stray detection in frames 2 and 5."""

    def frame(i, xy):
        out = xy + [SHIFT_PX, 0.0]
        if i % 2 == 0:
            out = out[1:]
        if i in (2, 5):
            out = np.vstack([out, [[3.0, 3.0]]])
        return out

    return _detections(truth, frame)


def _noisy(truth):
    rng = np.random.default_rng(7)
    return _detections(truth, lambda i, xy: xy + rng.normal(0.0, 0.5, xy.shape))


@pytest.fixture
def errors(monkeypatch):
    shown = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: shown.append((title, text)))
    return shown


@pytest.fixture
def page(qtbot, phantom, errors):
    scan, truth = phantom
    widget = ComparePage()
    qtbot.addWidget(widget)
    widget.resize(1300, 820)
    widget.set_scan(scan)
    assert widget.set_truth(truth)
    return widget


def _cell(page, row, column_name):
    return page.summaryTable.item(row, COLUMNS.index(column_name))


def test_table_figures_are_score_runs(page, phantom, errors):
    _, truth = phantom
    shifted, noisy = _shifted(truth), _noisy(truth)
    assert page.add_detections(shifted, "shifted")
    assert page.add_detections(noisy, "noisy")
    assert errors == []
    expected = [score_run(truth, shifted, label="shifted"), score_run(truth, noisy, label="noisy")]
    assert page.summaryTable.rowCount() == 2
    for row, score in enumerate(expected):
        t, e = score.totals, score.error
        assert _cell(page, row, "run").text() == score.label
        figures = {
            "recall\n%": t.recall, "precision\n%": t.precision, "F1\n%": t.f1, "mean\n(mm)": e.mean_mm,
            "SD\n(mm)": e.sd_mm, "RMS\n(mm)": e.rms_mm, "median\n(mm)": e.median_mm, "p95\n(mm)": e.p95_mm,
            "bias dx\n(mm)": e.bias_dx_mm, "bias dy\n(mm)": e.bias_dy_mm,
        }
        for column, value in figures.items():
            shown = _cell(page, row, column).data(Qt.UserRole)
            assert shown == pytest.approx(value, nan_ok=True), column
        assert _cell(page, row, "recall\n%").text() == f"{100 * t.recall:.1f}"
        assert _cell(page, row, "mean\n(mm)").text() == f"{e.mean_mm:.2f}"
    # the shifted run's known answer: 0.375 px x 1.25 mm = 0.46875 mm to the right, every pair
    shifted_score = expected[0]
    assert shifted_score.error.mean_mm == pytest.approx(SHIFT_PX * truth.pixel_spacing_mm[1])
    assert shifted_score.error.sd_mm == 0.0
    assert _cell(page, 0, "bias dx\n(mm)").text() == "0.47"
    assert _cell(page, 0, "bias dy\n(mm)").text() == "0.00"
    assert _cell(page, 0, "Shapiro–Wilk\n(normality)").text() == "not run"  # all errors equal
    n_truth = sum(len(f.points) for f in truth.frames)
    assert shifted_score.totals.n_missed == N_FRAMES // 2
    assert shifted_score.totals.recall == pytest.approx((n_truth - N_FRAMES // 2) / n_truth)
    welch = run_t_tests(expected)[1]
    assert _cell(page, 0, "Welch t-test\nvs first run").text() == "reference"
    assert _cell(page, 1, "Welch t-test\nvs first run").data(Qt.UserRole) == pytest.approx(welch.p_value)
    assert _cell(page, 1, "Shapiro–Wilk\n(normality)").data(Qt.UserRole) == pytest.approx(
        expected[1].normality.p_value)


def test_cutoff_and_method_rescore(page, phantom):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.set_cutoff(0.3)  # below the 0.5 mm shift: nothing matches
    assert _cell(page, 0, "recall\n%").data(Qt.UserRole) == 0.0
    assert page.scores[0].cutoff_mm == 0.3
    page.set_cutoff(5.0)
    page.set_method("greedy")
    assert page.scores[0].method == "greedy"
    assert _cell(page, 0, "recall\n%").data(Qt.UserRole) == pytest.approx(
        score_run(truth, _shifted(truth), method="greedy").totals.recall)


def test_frame_viewer_marks_points(page, phantom):
    scan, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.set_frame(2)
    status = page.frame_status(2)
    assert len(status.missed_xy) == 1 and len(status.incorrect_xy) == 1
    np.testing.assert_allclose(status.missed_xy, truth.frames[2].points[:1])
    np.testing.assert_allclose(status.incorrect_xy, [[3.0, 3.0]])
    n_correct = len(truth.frames[2].points) - 1
    assert len(status.correct_detection_xy) == n_correct
    # a line and a circle per correct pair, a ring for the missed point, a cross for the stray
    assert len(page.frameView.layer_items(STATUS_LAYER)) == 2 * n_correct + 2
    assert np.array_equal(page.frameView.image(), scan.display(2))
    assert "1 missed, 1 incorrect" in page.frameInfoLabel.text()
    page.set_frame(3)
    assert page.frameSlider.value() == 3 and page.frameSpin.value() == 3
    assert "0 missed, 0 incorrect" in page.frameInfoLabel.text()


def test_bad_frame_jumps(page, phantom):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    np.testing.assert_array_equal(page.bad_frames(), [0, 2, 4, 5, 6])
    page.set_frame(2)
    page.jump_bad(1)
    assert page.frame == 4
    page.jump_bad(1)
    assert page.frame == 5
    page.jump_bad(-1)
    assert page.frame == 4


def test_clicking_the_per_frame_plot_moves_the_frame_viewer(qtbot, page, phantom, screenshot_dir):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.add_detections(_noisy(truth), "noisy")
    page.select_run(0)
    page.show()
    qtbot.waitExposed(page)
    widget = page.perFramePlot
    for target, plot in ((5, page.countsPlot), (2, page.errorPlot)):
        box = plot.getViewBox()
        scene_point = box.mapViewToScene(QPointF(target + 0.2, 1.0))
        position = widget.mapFromScene(scene_point)
        with qtbot.waitSignal(page.frame_changed) as signal:
            qtbot.mouseClick(widget.viewport(), Qt.LeftButton, pos=QPoint(position.x(), position.y()))
        assert signal.args == [target]
        assert page.frame == target
        assert page.frameSlider.value() == target
        assert page.frameLines[0].value() == target
    assert "frame 2" in page.frameInfoLabel.text()
    page.set_frame(2)
    page.frameView.fit_to_window()
    page.grab().save(str(screenshot_dir / "compare_page.png"))


def test_selecting_a_run_shows_its_plots(page, phantom):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.add_detections(_noisy(truth), "noisy")
    assert page.selected_run.label == "noisy"  # the run just added
    page.select_run(0)
    assert page.selected_run.label == "shifted"
    x, y = page.incorrectCurve.getData()
    np.testing.assert_array_equal(x, np.arange(N_FRAMES))
    np.testing.assert_array_equal(y, [0, 0, 1, 0, 0, 1, 0, 0])
    assert page.histogramLayout.count() == 2 and page.scatterLayout.count() == 2  # toolbar + canvas
    assert "shifted" in page.testsText.toPlainText() and "noisy" in page.testsText.toPlainText()
    page.remove_run(0)
    assert [r.label for r in page.runs] == ["noisy"]
    assert page.frame_at_plot_x(3.4) == 3


def test_bad_files_are_refused_with_a_message(page, phantom, tmp_path, errors):
    _, truth = phantom
    doc = points_to_dict(_shifted(truth))
    doc["version"] = 9
    bad_version = tmp_path / "bad_version.json"
    bad_version.write_text(json.dumps(doc))
    assert not page.load_detections(bad_version)
    assert "bad_version.json" in errors[-1][1] and "version" in errors[-1][1]

    fewer = _shifted(truth)
    fewer.frames = fewer.frames[:3]
    path = save_points(fewer, tmp_path / "fewer.json")
    assert not page.load_detections(path)
    assert "fewer.json" in errors[-1][1] and "frames" in errors[-1][1]

    (tmp_path / "broken.json").write_text("{not json")
    assert not page.load_truth(tmp_path / "broken.json")
    assert "broken.json" in errors[-1][1] and "JSON" in errors[-1][1]
    assert not page.set_truth(_shifted(truth))
    assert "kind" in errors[-1][1]
    assert page.runs == []
    assert page.truth is truth


def test_load_files_from_disk(page, phantom, tmp_path, monkeypatch):
    _, truth = phantom
    paths = [save_points(_shifted(truth), tmp_path / "run_a.json"), save_points(_noisy(truth), tmp_path / "run_b.json")]
    monkeypatch.setattr(compare_page, "open_files", lambda *args: [str(p) for p in paths])
    page.choose_detections()
    assert [r.label for r in page.runs] == ["run_a", "run_b"]
    assert page.runs[0].path == paths[0]
    page.load_detections(paths[0])
    assert page.runs[-1].label == "run_a (2)"


def test_run_chain_now_adds_a_run(qtbot, page, phantom):
    scan, truth = phantom
    calls = []

    def detector(scan_arg, params, *, progress=None, cancel=None):
        calls.append(params)
        for i in range(scan_arg.n_frames):
            progress(i + 1, scan_arg.n_frames)
        return _shifted(truth)

    page._detector = detector
    page.set_params_provider(lambda: "current params")
    assert page.runChainButton.isEnabled()
    with qtbot.waitSignal(page.runs_changed, timeout=10_000):
        page.run_chain()
    qtbot.waitUntil(lambda: not page.busy(), timeout=10_000)
    assert calls == ["current params"]
    assert page.runs[-1].label == "chain"
    assert page.scores[-1].totals == score_run(truth, _shifted(truth)).totals
    assert page.progressBar.isHidden()


def test_run_chain_can_be_cancelled(qtbot, page):
    started = threading.Event()

    def detector(scan, params, *, progress=None, cancel=None):
        started.set()
        while not cancel():
            time.sleep(0.01)
        raise Cancelled("cancelled")

    page._detector = detector
    page.set_params_provider(lambda: None)
    page.run_chain()
    assert started.wait(10)
    assert page.cancelButton.isEnabled()
    page.cancelButton.click()
    qtbot.waitUntil(lambda: not page.busy(), timeout=10_000)
    assert page.runs == []
    assert "cancelled" in page.statusLabel.text()


def test_write_report_asks_before_replacing(qtbot, page, phantom, tmp_path, monkeypatch):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.add_detections(_noisy(truth), "noisy")
    out = tmp_path / "report"
    page.write_report(out)
    qtbot.waitUntil(lambda: not page.busy(), timeout=20_000)
    assert {p.name for p in out.iterdir()} >= {"summary.json", "table.md", "runs_error.png", "shifted", "noisy"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"][0]["error_mm"]["bias_dx"] == pytest.approx(0.46875)

    asked = []
    monkeypatch.setattr(dialogs, "confirm", lambda parent, title, text: asked.append(text) or False)
    page.remove_run(1)
    assert page.write_report(out) is None
    assert asked and str(out) in asked[0]
    assert (out / "runs_error.png").exists()  # untouched

    monkeypatch.setattr(dialogs, "confirm", lambda parent, title, text: True)
    page.write_report(out)
    qtbot.waitUntil(lambda: not page.busy(), timeout=20_000)
    assert not (out / "runs_error.png").exists()  # one run now: the single-run layout
    assert (out / "per_frame.png").exists()


def test_write_report_never_replaces_a_folder_utmr_did_not_write(qtbot, page, phantom, tmp_path, monkeypatch):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.docx").write_text("years of work")
    asked, errors = [], []
    monkeypatch.setattr(dialogs, "confirm", lambda parent, title, text: asked.append(text) or True)
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: errors.append(text))
    assert page.write_report(mine) is None
    assert not asked and errors and "did not write it" in errors[0]
    assert [p.name for p in mine.iterdir()] == ["chapter1.docx"]


def test_page_without_a_matching_scan_draws_on_a_blank_frame(qtbot, phantom, errors):
    _, truth = phantom
    widget = ComparePage()
    qtbot.addWidget(widget)
    widget.set_truth(truth)
    widget.add_detections(_shifted(truth), "shifted")
    width, height = truth.image_size
    assert widget.frameView.image().shape == (height, width)
    assert not widget.frameView.image().any()
    assert "no matching scan" in widget.frameInfoLabel.text()
    assert not widget.runChainButton.isEnabled()
    assert math.isfinite(widget.scores[0].error.mean_mm)


def test_page_follows_the_session(qtbot, phantom, tmp_path, errors, monkeypatch):
    from utmr.gui.session import Session
    from utmr.gui.settings import Settings

    scan, truth = phantom
    session = Session()
    settings = Settings.at_file(tmp_path / "settings.ini")
    seen = []
    widget = ComparePage(session, settings, None,
                         detector=lambda s, params, progress=None, cancel=None: seen.append(params) or _shifted(truth))
    qtbot.addWidget(widget)
    session.set_scan(scan)
    assert widget.set_truth(truth)
    assert np.array_equal(widget.frameView.image(), scan.display(0))
    widget.run_chain()
    qtbot.waitUntil(lambda: not widget.busy(), timeout=10_000)
    assert seen == [session.params]
    assert widget.runs[-1].label == "chain defaults"

    folder = tmp_path / "points"
    folder.mkdir()
    path = save_points(truth, folder / "truth.json")
    asked = []
    monkeypatch.setattr(dialogs, "open_file", lambda parent, title, start, filters: asked.append(start) or str(path))
    widget.choose_truth()
    widget.choose_truth()
    assert asked[1] == str(folder)  # the folder of the file chosen first
    assert widget.truth.n_frames == truth.n_frames


def test_run_chain_with_the_phantom_preset(qtbot, page, phantom):
    from utmr.pipeline import detect_scan, load_preset
    from utmr.resources import preset_path

    scan, truth = phantom
    params = load_preset(preset_path("phantom"))
    page.set_params_provider(lambda: params)
    with qtbot.waitSignal(page.runs_changed, timeout=30_000):
        page.run_chain()
    qtbot.waitUntil(lambda: not page.busy(), timeout=30_000)
    expected = score_run(truth, detect_scan(scan, params))
    assert page.scores[0].totals == expected.totals
    assert page.scores[0].error == expected.error
    assert _cell(page, 0, "recall\n%").data(Qt.UserRole) == pytest.approx(expected.totals.recall)
    assert _cell(page, 0, "mean\n(mm)").text() == f"{expected.error.mean_mm:.2f}"
    assert expected.totals.n_correct > 0


def test_every_column_is_as_wide_as_its_text(qtbot, page, phantom, screenshot_dir):
    _, truth = phantom
    page.add_detections(_shifted(truth), "shifted")
    page.add_detections(_noisy(truth), "noisy")
    page.show()
    qtbot.waitExposed(page)
    table, header = page.summaryTable, page.summaryTable.horizontalHeader()
    for column in range(len(COLUMNS)):
        wanted = max(table.sizeHintForColumn(column), header.sectionSizeHint(column))
        assert header.sectionSize(column) >= wanted, COLUMNS[column]
    table.horizontalScrollBar().setValue(table.horizontalScrollBar().maximum())
    last = len(COLUMNS) - 1
    assert header.sectionViewportPosition(last) + header.sectionSize(last) <= table.viewport().width()
    page.grab().save(str(screenshot_dir / "compare_page_tests_columns.png"))
