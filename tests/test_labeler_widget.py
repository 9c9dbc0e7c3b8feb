"""The labeller widget with real mouse and key events (pytest-qt, offscreen): clicks land on the
sub-pixel position under the cursor at zooms 1, 2.5 and 4, scrolled; drag, delete, keys, table,
pre-label through the worker, closing; a screenshot on the shared real series."""

import json

import os

import numpy as np
import pytest
from PyQt5.QtCore import QPoint, QPointF, Qt
from PyQt5.QtGui import QMouseEvent
from PyQt5.QtTest import QTest
from PyQt5.QtWidgets import QApplication

from utmr.gui import dialogs
from utmr.labeler.model import EDITED, HAND, PREDICTED, LabelModel
from utmr.labeler.widget import LabelerWidget, run_standalone
from utmr.points import load_points
from utmr.scan import Scan, Window, read_scan

SIZE = 1000


def make_scan(n=4, size=SIZE):
    rng = np.random.default_rng(1)
    frames = rng.uniform(0, 1000, (n, size, size)).astype(np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(0.9, 0.9), name="synthetic", window=Window(500, 1000))


@pytest.fixture
def labeler(qtbot, tmp_path):
    widget = LabelerWidget()
    qtbot.addWidget(widget)
    widget.resize(1300, 800)
    widget.show()
    qtbot.waitExposed(widget)
    widget.set_scan(make_scan(), tmp_path / "truth.json")
    QApplication.processEvents()
    return widget


def hand_image_xy(view, pos):
    """Image coordinate under viewport pixel ``pos``, computed by hand from zoom and scroll bars."""
    z = view.zoom()
    return (
        (pos.x() + 0.5 + view.horizontalScrollBar().value()) / z - 0.5,
        (pos.y() + 0.5 + view.verticalScrollBar().value()) / z - 0.5,
    )


def send_move(widget, pos, buttons=Qt.NoButton):
    event = QMouseEvent(QMouseEvent.MouseMove, QPointF(pos), widget.mapToGlobal(pos), Qt.NoButton, buttons, Qt.NoModifier)
    QApplication.sendEvent(widget, event)


@pytest.mark.parametrize(
    "zoom, scroll",
    [(1.0, (0, 0)), (1.0, (137, 61)), (2.5, (0, 0)), (2.5, (811, 433)), (4.0, (1500, 1777))],
)
def test_clicks_store_the_subpixel_position_under_the_cursor(labeler, zoom, scroll):
    view = labeler.view
    view.set_zoom(zoom)
    view.scroll_to(*scroll)
    QApplication.processEvents()
    assert (view.horizontalScrollBar().value(), view.verticalScrollBar().value()) == scroll
    visible = view.visible_image_rect()
    rng = np.random.default_rng(int(zoom * 10) + scroll[0])
    expected = []
    for _ in range(4):
        target = (rng.uniform(visible.left() + 20, visible.right() - 20), rng.uniform(visible.top() + 20, visible.bottom() - 20))
        pos = view.image_to_widget(*target).toPoint()
        QTest.mouseClick(view.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
        hx, hy = hand_image_xy(view, pos)
        expected.append((hx, hy))
        assert abs(hx - target[0]) <= 0.5 / zoom + 1e-9 and abs(hy - target[1]) <= 0.5 / zoom + 1e-9
    stored = load_points(labeler.model.path).frames[0].points
    assert stored.shape == (4, 2)
    np.testing.assert_allclose(stored, np.array(expected), atol=0.1)
    np.testing.assert_allclose(stored, np.array(expected), atol=1e-9)
    assert labeler.model.origins() == [HAND] * 4


def test_click_on_fitted_real_series_lands_on_the_pixel_drawn(qtbot, kcl_series, tmp_path):
    scan = read_scan(kcl_series)
    widget = LabelerWidget()
    qtbot.addWidget(widget)
    widget.resize(1200, 760)
    widget.show()
    qtbot.waitExposed(widget)
    widget.set_scan(scan, tmp_path / "kcl.json")
    widget.showPointsCheck.setChecked(False)
    view = widget.view
    QApplication.processEvents()
    assert view.is_fitted()
    grab = view.viewport().grab().toImage()
    gray = scan.display(0)
    pos = view.image_to_widget(161.3, 211.8).toPoint()
    QTest.mouseClick(view.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
    (x, y), = widget.model.frame_points()
    col, row = view.pixel_index(x, y)
    assert grab.pixelColor(pos).red() == gray[row, col]
    assert abs(x - 161.3) <= 0.5 / view.zoom() and abs(y - 211.8) <= 0.5 / view.zoom()


def test_drag_moves_a_point_by_the_mouse_offset_as_one_undo_step(labeler):
    view, model = labeler.view, labeler.model
    view.set_zoom(4.0)
    view.scroll_to(400, 400)
    model.add_point(130.25, 125.75)
    start = view.image_to_widget(130.25, 125.75).toPoint()
    grabbed = hand_image_xy(view, start)
    vp = view.viewport()
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    assert model.selected == 0
    for k in range(1, 5):
        send_move(vp, start + QPoint(5 * k, -3 * k), Qt.LeftButton)
    end = start + QPoint(20, -12)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, end)
    (x, y), = model.frame_points()
    assert x == pytest.approx(130.25 + 20 / 4.0) and y == pytest.approx(125.75 - 12 / 4.0)
    assert grabbed != (x, y)
    assert len(model.frame_points()) == 1  # no point added by the release
    assert model.undo_description() == "move point"
    QTest.keyClick(view, Qt.Key_Z, Qt.ControlModifier)
    assert model.frame_points().tolist() == [[130.25, 125.75]]
    QTest.keyClick(view, Qt.Key_Z, Qt.ControlModifier | Qt.ShiftModifier)
    assert model.frame_points()[0] == pytest.approx([135.25, 122.75])


def test_right_click_and_delete_key_remove_points_shift_click_adds_close(labeler):
    view, model = labeler.view, labeler.model
    view.set_zoom(2.5)
    view.scroll_to(100, 100)
    model.add_point(80.0, 70.0)
    pos = view.image_to_widget(80.0, 70.0).toPoint()
    QTest.mouseClick(view.viewport(), Qt.LeftButton, Qt.ShiftModifier, pos + QPoint(2, 0))
    assert len(model.frame_points()) == 2
    QTest.mouseClick(view.viewport(), Qt.LeftButton, Qt.NoModifier, pos + QPoint(1, 0))
    assert len(model.frame_points()) == 2  # a plain click next to a point selects it
    QTest.mouseClick(view.viewport(), Qt.RightButton, Qt.NoModifier, pos)
    assert len(model.frame_points()) == 1
    model.select(0)
    QTest.keyClick(view, Qt.Key_Delete)
    assert len(model.frame_points()) == 0
    assert model.frame_state() == "empty"


def test_keyboard_navigation_and_frame_actions(labeler):
    view, model = labeler.view, labeler.model
    model.add_point(10.0, 10.0)
    model.add_point(20.0, 20.0)
    QTest.keyClick(view, Qt.Key_Right)
    assert model.frame == 1 and labeler.frameSpin.value() == 1 and labeler.frameList.currentRow() == 1
    assert "NOT LOOKED AT" in labeler.stateBanner.banner_text()
    QTest.keyClick(view, Qt.Key_C)
    assert model.frame_points().tolist() == [[10.0, 10.0], [20.0, 20.0]]
    QTest.keyClick(view, Qt.Key_Tab)
    assert model.selected == 0
    QTest.keyClick(view, Qt.Key_Right, Qt.AltModifier)
    QTest.keyClick(view, Qt.Key_Down, Qt.AltModifier | Qt.ShiftModifier)
    assert model.frame_points()[0] == pytest.approx([10.1, 11.0])
    QTest.keyClick(view, Qt.Key_Right)
    QTest.keyClick(view, Qt.Key_E)
    assert model.frame_state(2) == "empty"
    assert "nothing here" in labeler.stateBanner.banner_text()
    items = [labeler.frameList.item(i).text() for i in range(4)]
    assert "empty" in items[2] and "not looked at" in items[3] and "2 points" in items[1]
    QTest.keyClick(view, Qt.Key_Home)
    assert model.frame == 0
    QTest.keyClick(view, Qt.Key_N)
    assert model.frame == 3
    QTest.keyClick(view, Qt.Key_Left)
    QTest.keyClick(view, Qt.Key_End)
    assert model.frame == 3
    QTest.keyClick(view, Qt.Key_Return)
    assert model.frame_state(3) == "empty"
    QTest.keyClick(view, Qt.Key_H)
    assert not labeler.showPointsCheck.isChecked() and view.layer_items("points") == []
    doc = json.loads(model.path.read_text())
    assert [f.get("status") for f in doc["frames"]] == [None, None, None, None]


def test_jump_to_frame_with_the_spin_box_and_the_frame_list(labeler, qtbot):
    QTest.keyClick(labeler.view, Qt.Key_G)
    assert labeler.frameSpin.hasFocus()
    QTest.keyClicks(labeler.frameSpin, "2")
    QTest.keyClick(labeler.frameSpin, Qt.Key_Return)
    assert labeler.model.frame == 2
    assert labeler.model.frame_state(2) == "unlabelled"  # Enter in the box jumps, does not confirm
    qtbot.waitUntil(labeler.view.hasFocus)
    labeler.frameList.setCurrentRow(1)
    assert labeler.model.frame == 1


def test_table_edits_move_points_and_selection_follows(labeler):
    model, table = labeler.model, labeler.pointsTable
    model.add_point(5.0, 6.0)
    model.add_point(7.0, 8.0)
    assert table.rowCount() == 2 and table.item(1, 0).text() == "7.00"
    table.item(0, 0).setText("12.5")
    assert model.frame_points()[0].tolist() == [12.5, 6.0]
    table.item(1, 1).setText("not a number")
    assert model.frame_points()[1].tolist() == [7.0, 8.0] and table.item(1, 1).text() == "8.00"
    table.selectRow(1)
    assert model.selected == 1
    model.select(0)
    assert [i.row() for i in table.selectionModel().selectedRows()] == [0]


def test_pre_label_runs_in_a_worker_and_waits_for_confirmation(labeler, qtbot):
    model, view = labeler.model, labeler.view
    labeler.set_predictor(lambda i: np.array([[50.0, 60.0], [70.5, 80.25]]), "fake")
    QTest.keyClick(view, Qt.Key_P)
    with qtbot.waitSignal(labeler.prelabel_task.finished, timeout=10_000):
        pass
    QApplication.processEvents()
    assert model.origins() == [PREDICTED, PREDICTED]
    assert model.frame_state() == "unconfirmed"
    assert "NOT CONFIRMED" in labeler.stateBanner.banner_text()
    assert load_points(model.path).frames[0].status == "unlabelled"
    view.set_zoom(4.0)
    view.center_on(50.0, 60.0)
    start = view.image_to_widget(50.0, 60.0).toPoint()
    QTest.mousePress(view.viewport(), Qt.LeftButton, Qt.NoModifier, start)
    send_move(view.viewport(), start + QPoint(8, 0), Qt.LeftButton)
    QTest.mouseRelease(view.viewport(), Qt.LeftButton, Qt.NoModifier, start + QPoint(8, 0))
    assert model.origins() == [EDITED, PREDICTED] and model.confirmed() == [True, False]
    QTest.keyClick(view, Qt.Key_Return)
    assert model.confirmed() == [True, True] and model.frame_state() == "labelled"
    assert labeler.prelabelButton.isEnabled()


def test_pre_label_failure_is_a_message_not_a_crash(labeler, qtbot):
    messages = []
    labeler.message.connect(messages.append)

    def broken(i):
        raise RuntimeError("detector exploded")

    labeler.set_predictor(broken, "broken")
    labeler.pre_label()
    with qtbot.waitSignal(labeler.prelabel_task.finished, timeout=10_000):
        pass
    assert any("detector exploded" in m for m in messages)
    assert labeler.model.frame_state() == "unlabelled"


def test_window_level_changes_the_display_only(labeler):
    before = labeler.view.image().copy()
    labeler.centerSpin.setValue(200.0)
    labeler.widthSpin.setValue(100.0)
    after = labeler.view.image()
    assert not np.array_equal(before, after)
    assert np.array_equal(after, labeler.scan.display(0, Window(200.0, 100.0)))
    labeler.windowResetButton.click()
    assert np.array_equal(labeler.view.image(), before)


def test_closing_asks_only_when_autosave_is_off(labeler, monkeypatch):
    asked = []
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: asked.append(a) or dialogs.CANCEL)
    labeler.model.add_point(1.0, 1.0)
    assert labeler.can_close() and not asked
    labeler.autosaveCheck.setChecked(False)
    labeler.model.add_point(2.0, 2.0)
    assert not labeler.can_close() and len(asked) == 1
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.SAVE)
    assert labeler.can_close()
    assert load_points(labeler.model.path).frames[0].points.shape == (2, 2)


def test_open_refuses_a_mismatched_file_with_a_message(labeler, tmp_path, monkeypatch):
    other = Scan.from_arrays(np.zeros((4, 10, 10), np.float32), name="small")
    bad = tmp_path / "small.json"
    LabelModel.for_scan(other, bad)
    errors = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: errors.append(text))
    assert not labeler.open_points(bad)
    assert "small.json" in errors[0] and "image_size" in errors[0]
    assert labeler.model.path == tmp_path / "truth.json"


def test_save_as_and_export_through_dialogs(labeler, tmp_path, monkeypatch):
    errors = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: errors.append(text))
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(tmp_path / "copy.json"))
    labeler.model.add_point(3.0, 4.0)
    assert labeler.save_as_dialog()
    assert labeler.model.path == tmp_path / "copy.json"
    assert load_points(tmp_path / "copy.json").frames[0].points.tolist() == [[3.0, 4.0]]
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(tmp_path / "x.mrk.json"))
    labeler.export_dialog()  # the synthetic scan has no DICOM geometry
    assert errors and "no patient geometry" in errors[0]
    assert not (tmp_path / "x.mrk.json").exists()


def test_a_failed_save_says_why_and_keeps_the_labels(labeler, tmp_path, monkeypatch):
    errors = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: errors.append(text))
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(blocker / "labels.json"))  # cannot exist
    labeler.model.add_point(3.0, 4.0)
    assert not labeler.save_as_dialog()
    assert errors and "labels.json" in errors[0] and "is a file, not a folder" in errors[0]
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    assert not labeler.save()  # to its labels file, which the fixture gave it
    assert "truth.json: cannot write it (No space left on device)" in errors[1]
    assert labeler.model.points.frames[0].points.tolist() == [[3.0, 4.0]]


def test_standalone_window_and_screenshot_on_the_real_series(qtbot, kcl_series, tmp_path, screenshot_dir):
    scan = read_scan(kcl_series)
    window = run_standalone(scan, tmp_path / "kcl_truth.json")
    qtbot.addWidget(window)
    window.resize(1500, 900)
    window.show()
    qtbot.waitExposed(window)
    labeler = window.labeler
    model = labeler.model
    for x, y in ((168.0, 152.2), (163.2, 172.6), (155.0, 200.4)):
        model.add_point(x, y)
    model.next_frame()
    model.mark_empty()
    model.go_to(2)
    model.pre_label(lambda i: np.array([[166.0, 190.0], [160.0, 230.0]]))
    model.go_to(0)
    model.select(1)
    labeler.view.set_zoom(2.5, anchor=(162.0, 180.0))
    labeler.view.center_on(162.0, 180.0)
    QApplication.processEvents()
    assert "kcl_truth.json" in window.windowTitle()
    path = screenshot_dir / "labeller_real.png"
    assert window.grab().save(str(path))
    assert path.stat().st_size > 10_000
    model.go_to(2)
    model.add_point(163.2, 172.6)
    labeler.view.set_zoom(4.0)
    labeler.view.center_on(163.0, 195.0)
    QApplication.processEvents()
    assert window.grab().save(str(screenshot_dir / "labeller_unconfirmed.png"))
    states = [labeler.frameList.item(i).data(Qt.UserRole) for i in range(3)]
    assert states == ["labelled", "empty", "unconfirmed"]
    frames = labeler.frameList
    longest = max(frames.fontMetrics().horizontalAdvance(frames.item(i).text()) for i in range(3))
    assert longest <= frames.viewport().width()  # "3 pts, 2 unconfirmed" is not elided
    window.tabs.setCurrentWidget(window.visualiser)
    assert window.visualiser.truth is model.points
    assert len(window.visualiser.view.layer_items("truth")) == 3
    window.close()


def test_chain_predictor_gives_what_detect_gives_with_the_prior_built_first():
    from utmr.labeler.widget import chain_predictor
    from utmr.phantom import generate_phantom
    from utmr.pipeline import detect_scan, load_preset
    from utmr.resources import preset_path

    scan = generate_phantom("good_contrast", seed=0, n_frames=12).to_scan()
    params = load_preset(preset_path("phantom"))  # tracking and motion on (10 frames): both need the prior
    expected = detect_scan(scan, params)
    predict = chain_predictor(scan, params)
    for index in (9, 4, 5, 11):  # a jump (frames 0-8 run first), back, on, and on past a gap
        assert predict(index) == pytest.approx(expected.frames[index].points), index
