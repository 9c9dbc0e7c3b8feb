"""Recovery files: labels of a scan without a labels file are autosaved to the user's data
folder (here tmp_path, through $UTMR_DATA_DIR) after every change; opening the scan again offers
to restore them (real clicks on the Restore / Discard box); Save as deletes the file; a corrupt
one is a message naming it. The model parts run without Qt."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from PyQt5.QtCore import Qt, QTimer
from PyQt5.QtTest import QTest
from PyQt5.QtWidgets import QApplication, QMessageBox

from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.labeler import recovery
from utmr.labeler import widget as widget_module
from utmr.labeler.model import LabelModel
from utmr.labeler.widget import LabelerWidget
from utmr.points import load_points
from utmr.scan import Scan, Window

TARGETS = [(40.3, 52.7), (80.2, 61.6), (120.1, 30.4)]


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    """Recovery files in tmp_path/data; closing a widget at the end discards (never a modal box)."""
    monkeypatch.setenv(recovery.DATA_DIR_ENV, str(tmp_path / "data"))
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)
    return tmp_path / "data"


def make_scan(name="phantom 7/a", n=4, size=160):
    frames = np.random.default_rng(3).uniform(0, 1000, (n, size, size)).astype(np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(0.9, 0.9), name=name, window=Window(500, 1000))


def open_labeler(qtbot, scan):
    widget = LabelerWidget()
    qtbot.addWidget(widget)
    widget.resize(1300, 800)
    widget.show()
    qtbot.waitExposed(widget)
    widget.set_scan(scan)
    QApplication.processEvents()
    return widget


def click_image(widget, x, y):
    QTest.mouseClick(widget.view.viewport(), Qt.LeftButton, Qt.NoModifier, widget.view.image_to_widget(x, y).toPoint())


def answer_box(qtbot, button_text, seen, screenshot=None):
    """Click ``button_text`` in the next message box as soon as it shows (a real click)."""

    def attempt(tries=100):
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox):
            seen.append(box.text())
            if screenshot is not None:
                box.grab().save(str(screenshot))
            button = next(b for b in box.buttons() if b.text() == button_text)
            QTest.mouseClick(button, Qt.LeftButton)
        elif tries:
            QTimer.singleShot(20, lambda: attempt(tries - 1))

    QTimer.singleShot(0, attempt)


# -- model and files (no Qt) ---------------------------------------------------------------------


def test_recovery_file_is_named_from_the_scan_in_the_data_folder(isolated):
    path = recovery.recovery_path(make_scan())
    assert path.parent == isolated / "labeller-recovery"
    assert path.name.startswith("phantom_7_a_160x160_4f_") and path.name.endswith(".truth.json")
    assert recovery.recovery_path(make_scan()) == path
    assert recovery.recovery_path(make_scan(n=5)) != path and recovery.recovery_path(make_scan(size=80)) != path


def test_scans_that_share_a_name_do_not_share_a_recovery_file(isolated):
    a = make_scan()
    b = dataclasses.replace(a, path=Path("/data/other/series"))
    c = dataclasses.replace(a, path=Path("/data/one/series"))
    colon, slash = dataclasses.replace(a, name="a:b"), dataclasses.replace(a, name="a/b")
    names = {recovery.recovery_path(s).name for s in (a, b, c, colon, slash)}
    assert len(names) == 5


def test_files_set_aside_never_replace_each_other(tmp_path):
    path = tmp_path / "x.truth.json"
    kept = []
    for text in ("first", "second"):
        path.write_text(text)
        kept.append(recovery.set_aside(path))
    assert kept[0] != kept[1] and [k.read_text() for k in kept] == ["first", "second"] and not path.exists()


def test_model_without_a_file_writes_the_recovery_file_after_every_change(tmp_path):
    scan, path = make_scan(), tmp_path / "rec" / "r.truth.json"
    model = LabelModel.for_scan(scan, recovery_path=path)
    assert not path.exists()  # nothing to keep yet
    model.add_point(10.0, 20.0)
    assert load_points(path).frames[0].points.tolist() == [[10.0, 20.0]]
    model.move_point(0, 11.5, 20.0)
    assert load_points(path).frames[0].points.tolist() == [[11.5, 20.0]]
    model.go_to(1)
    model.mark_empty()
    assert load_points(path).frames[1].status is None and load_points(path).frames[2].status == "unlabelled"
    model.undo()
    assert load_points(path).frames[1].status == "unlabelled"
    assert model.needs_saving and model.path is None  # still asks before closing: not the user's file
    restored = LabelModel.from_recovery(scan, path)
    assert restored.points == model.points and restored.dirty and restored.recovery_path == path


def test_save_as_deletes_the_recovery_file_and_autosaves_to_the_chosen_file(tmp_path):
    path, chosen = tmp_path / "r.truth.json", tmp_path / "mine.json"
    model = LabelModel.for_scan(make_scan(), recovery_path=path)
    model.add_point(10.0, 20.0)
    model.save_as(chosen)
    assert not path.exists() and model.recovery_path is None
    model.add_point(30.0, 40.0)
    assert not path.exists() and len(load_points(chosen).frames[0].points) == 2


def test_unreadable_recovery_files_are_refused_naming_the_file_and_field(tmp_path):
    scan, path = make_scan(), tmp_path / "r.truth.json"
    path.write_text('{"format": "utmr.points", "version": 1, "kind": "truth", "frames": [')
    with pytest.raises(UtmrError, match=r"r\.truth\.json: not valid JSON"):
        LabelModel.from_recovery(scan, path)
    model = LabelModel.for_scan(scan, recovery_path=path)
    model.add_point(1.0, 2.0)
    doc = json.loads(path.read_text())
    doc["frames"][0]["origin"] = ["somebody"]
    path.write_text(json.dumps(doc))
    with pytest.raises(UtmrError, match=r"r\.truth\.json: frames\[0\]\.origin"):
        LabelModel.from_recovery(scan, path)
    LabelModel.for_scan(scan, recovery_path=path).add_point(1.0, 2.0)
    with pytest.raises(UtmrError, match=r"r\.truth\.json: does not match .*image_size"):
        LabelModel.from_recovery(make_scan(size=80), path)
    with pytest.raises(UtmrError, match=r"r\.truth\.json: scan: the file is for 'phantom 7/a'"):
        LabelModel.from_recovery(make_scan(name="phantom 7:a"), path)


# -- the widget ----------------------------------------------------------------------------------


def test_labelling_without_save_as_autosaves_to_the_recovery_file(qtbot, screenshot_dir):
    scan = make_scan()
    widget = open_labeler(qtbot, scan)
    path = recovery.recovery_path(scan)
    assert widget.model.recovery_path == path and not path.exists()
    assert str(path) in widget.fileLabel.text() and widget.fileLabel.toolTip() == str(path)
    for k, (x, y) in enumerate(TARGETS, start=1):
        click_image(widget, x, y)
        assert len(load_points(path).frames[0].points) == k
    QTest.keyClick(widget.view, Qt.Key_Right)
    QTest.keyClick(widget.view, Qt.Key_E)
    assert load_points(path).frames[1].status is None
    QTest.keyClick(widget.view, Qt.Key_Z, Qt.ControlModifier)
    assert load_points(path).frames[1].status == "unlabelled"
    assert "autosaved to the recovery file" in widget.fileLabel.text()
    qtbot.wait(20)  # the layout passes for the file box's new height
    widget.grab().save(str(screenshot_dir / "labeller_recovery_file.png"))


def test_reopening_offers_restore_and_restores_the_same_points(qtbot, screenshot_dir):
    scan = make_scan()
    first = open_labeler(qtbot, scan)
    for x, y in TARGETS:
        click_image(first, x, y)
    QTest.keyClick(first.view, Qt.Key_Right)
    QTest.keyClick(first.view, Qt.Key_E)
    labelled = first.model.points
    # the first labeller "crashes": it is never closed; the scan is opened again
    seen = []
    answer_box(qtbot, "Restore", seen, screenshot_dir / "labeller_restore_box.png")
    second = open_labeler(qtbot, scan)
    assert len(seen) == 1 and str(recovery.recovery_path(scan)) in seen[0] and "2 of 4 frames checked" in seen[0]
    assert second.model.points == labelled and second.model.path is None
    assert second.model.frame_points(0) == pytest.approx(np.array(TARGETS), abs=0.5)
    assert second.model.needs_saving and second.title().endswith("* (phantom 7/a)")
    click_image(second, 140.0, 140.0)  # goes on autosaving to the same file
    assert len(load_points(recovery.recovery_path(scan)).frames[second.model.frame].points) >= 1


def test_discard_deletes_the_recovery_file_and_starts_afresh(qtbot):
    scan = make_scan()
    first = open_labeler(qtbot, scan)
    click_image(first, *TARGETS[0])
    seen = []
    answer_box(qtbot, "Discard", seen)
    second = open_labeler(qtbot, scan)
    assert len(seen) == 1
    assert not recovery.recovery_path(scan).exists() and second.model.n_checked() == 0
    click_image(second, *TARGETS[1])
    assert load_points(recovery.recovery_path(scan)).frames[0].points == pytest.approx(np.array([TARGETS[1]]), abs=0.5)


def test_no_box_when_a_labels_file_is_given_or_nothing_to_restore(qtbot, tmp_path, monkeypatch):
    asked = []
    monkeypatch.setattr(widget_module, "ask_restore", lambda *a: asked.append(a) or True)
    scan = make_scan()
    open_labeler(qtbot, scan)
    assert not asked  # no recovery file yet
    first = open_labeler(qtbot, scan)
    click_image(first, *TARGETS[0])
    widget = LabelerWidget()
    qtbot.addWidget(widget)
    widget.set_scan(scan, tmp_path / "chosen.json")
    assert not asked and widget.model.recovery_path is None
    open_labeler(qtbot, scan)
    assert len(asked) == 1


def test_save_as_removes_the_recovery_file(qtbot, tmp_path, monkeypatch):
    scan = make_scan()
    widget = open_labeler(qtbot, scan)
    click_image(widget, *TARGETS[0])
    assert recovery.recovery_path(scan).exists()
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(tmp_path / "mine.json"))
    widget.saveAsButton.click()
    assert not recovery.recovery_path(scan).exists()
    assert widget.model.path == tmp_path / "mine.json" and str(tmp_path / "mine.json") in widget.fileLabel.text()
    click_image(widget, *TARGETS[1])
    assert not recovery.recovery_path(scan).exists() and len(load_points(tmp_path / "mine.json").frames[0].points) == 2


def test_closing_with_discard_deletes_the_recovery_file(qtbot, monkeypatch):
    scan = make_scan()
    widget = open_labeler(qtbot, scan)
    click_image(widget, *TARGETS[0])
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.CANCEL)
    assert not widget.can_close() and recovery.recovery_path(scan).exists()
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)
    assert widget.can_close() and not recovery.recovery_path(scan).exists()


@pytest.mark.parametrize(
    "corrupt, problem",
    [
        (lambda p: p.write_bytes(b'{"format": "utmr.points", "frames": [\x00'), "not valid JSON"),
        (lambda p: p.write_text(p.read_text().replace('"image_size"', '"image_sighs"')), "image_size"),
    ],
    ids=["truncated", "missing-field"],
)
def test_corrupt_recovery_file_is_a_message_naming_it_not_a_crash(qtbot, monkeypatch, corrupt, problem):
    scan = make_scan()
    first = open_labeler(qtbot, scan)
    click_image(first, *TARGETS[0])
    path = recovery.recovery_path(scan)
    corrupt(path)
    errors = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: errors.append(text))
    monkeypatch.setattr(widget_module, "ask_restore", lambda *a: pytest.fail("offered an unreadable file"))
    second = open_labeler(qtbot, scan)
    assert len(errors) == 1 and errors[0].startswith(f"{path}: ") and problem in errors[0]
    [kept] = path.parent.glob(path.name + ".*" + recovery.UNREADABLE_SUFFIX)
    assert str(kept) in errors[0] and not path.exists()
    assert second.model.n_checked() == 0 and second.model.recovery_path == path
    click_image(second, *TARGETS[1])
    assert len(load_points(path).frames[0].points) == 1
