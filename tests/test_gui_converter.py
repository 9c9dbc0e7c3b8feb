"""The converter page, offscreen: the shared real series read, shown and converted through it."""

import json
from pathlib import Path

import numpy as np
import pytest
from PyQt5.QtCore import Qt

from utmr.convert import convert_scan
from utmr.gui import dialogs
from utmr.gui.converter_page import ConverterPage, default_output_folder, output_problem
from utmr.gui.session import Session
from utmr.gui.settings import Settings
from utmr.header import header_rows
from utmr.scan import Scan, read_scan

WAIT_MS = 60_000


@pytest.fixture
def home(tmp_path, monkeypatch):
    """A home folder of the test's own (the default output goes under ~/utmr-converted)."""
    folder = tmp_path / "home"
    folder.mkdir()
    monkeypatch.setenv("HOME", str(folder))
    return folder


@pytest.fixture
def page(qtbot, tmp_path, monkeypatch, home):
    def unexpected(*args, **kwargs):
        raise AssertionError(f"unexpected dialog: {args[1:3]}")

    monkeypatch.setattr(dialogs, "confirm", unexpected)
    monkeypatch.setattr(dialogs, "error", unexpected)
    widget = ConverterPage(Session(), Settings.at_file(tmp_path / "settings.ini"))
    qtbot.addWidget(widget)
    widget.resize(1200, 800)
    widget.show()
    qtbot.waitExposed(widget)
    yield widget
    widget.shutdown()


def wait_idle(page, qtbot):
    qtbot.waitUntil(lambda: not page.busy(), timeout=WAIT_MS)


def table_rows(page):
    table = page.headerTable
    return [(table.item(r, 0).text(), table.item(r, 1).text()) for r in range(table.rowCount())]


def test_convert_the_shared_series_through_the_page(page, qtbot, kcl_series, tmp_path, screenshot_dir):
    qtbot.keyClicks(page.sourceEdit, str(kcl_series))
    qtbot.keyClick(page.sourceEdit, Qt.Key_Return)
    assert page.busy()
    wait_idle(page, qtbot)
    assert table_rows(page) == header_rows(page.scan)
    assert ("Manufacturer", "Philips Medical Systems") in table_rows(page)
    assert "fps" in page.fpsSpin.specialValueText() and "1.8" in page.fpsSpin.specialValueText()
    # not beside the source (the shared data is read-only) but in the user's home
    assert page.outputEdit.text() == str(Path.home() / "utmr-converted" / "kcl_tse_wire")
    assert page.outputEdit.text() == str(default_output_folder(page.scan))
    table = page.headerTable
    last = table.visualRect(table.model().index(table.rowCount() - 1, 1))
    assert last.bottom() <= table.viewport().height()  # every header row shown, none cut off
    page.grab().save(str(screenshot_dir / "converter_page.png"))

    out = tmp_path / "converted"
    page.outputEdit.setText(str(out))
    page.bitsCombo.setCurrentIndex(1)
    page.fpsSpin.setValue(4.0)
    qtbot.mouseClick(page.convertButton, Qt.LeftButton)
    assert page.busy() and page.cancelButton.isEnabled() and not page.convertButton.isEnabled()
    wait_idle(page, qtbot)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["bits"] == 16 and manifest["fps"] == 4.0 and len(manifest["frames"]) == 100
    assert (out / "scan.mp4").is_file()
    assert page.progressBar.value() == page.progressBar.maximum()
    assert "Wrote 100 PNG frames" in page.statusLabel.text()
    back = read_scan(out)
    assert np.array_equal(back.raw, page.scan.raw.astype(np.uint16))


def test_asks_before_replacing_a_non_empty_output(page, qtbot, tmp_path, monkeypatch):
    frames = np.linspace(0, 1000, 3 * 8 * 6, dtype=np.float32).reshape(3, 8, 6)
    source = tmp_path / "source"
    convert_scan(Scan.from_arrays(frames, frame_interval_s=0.5), source, video=False)  # a PNG folder
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    asked = []
    monkeypatch.setattr(dialogs, "confirm", lambda *a: asked.append(a[2]) or False)
    page.outputEdit.setText(str(out))
    page.set_source(source)
    wait_idle(page, qtbot)
    page.convert()  # a folder utmr did not write: refused without asking, never replaced
    assert not asked and (out / "keep.txt").read_text() == "mine" and not page.busy()
    assert "did not write it" in page.statusLabel.text()
    (out / "keep.txt").unlink()
    convert_scan(Scan.from_arrays(frames[:2], frame_interval_s=0.5), out, video=False)  # an earlier conversion
    page.convert()
    assert asked and "utmr wrote earlier" in asked[0]
    assert "kept" in page.statusLabel.text() and len(list(out.glob("*.png"))) == 2
    monkeypatch.setattr(dialogs, "confirm", lambda *a: True)
    page.convert()
    wait_idle(page, qtbot)
    assert len(list(out.glob("*.png"))) == 3 and (out / "manifest.json").is_file()


def test_cancel_leaves_nothing_behind(page, qtbot, kcl_series, tmp_path):
    page.set_source(kcl_series)
    wait_idle(page, qtbot)
    out = tmp_path / "never"
    page.outputEdit.setText(str(out))
    page.convert()
    qtbot.mouseClick(page.cancelButton, Qt.LeftButton)
    wait_idle(page, qtbot)
    assert not out.exists()
    assert "Cancelled" in page.statusLabel.text()
    assert "cancelled" in page.logView.toPlainText()


def test_skipped_files_are_logged_and_errors_shown(page, qtbot, tmp_path):
    folder = tmp_path / "mixed"
    convert_scan(Scan.from_arrays(np.zeros((2, 4, 4), np.float32)), folder, video=False)
    (folder / "notes.txt").write_text("not a frame")
    page.set_source(folder)
    wait_idle(page, qtbot)
    assert "skipped notes.txt" in page.logView.toPlainText()
    page.set_source(tmp_path / "missing")
    wait_idle(page, qtbot)
    assert "no such file or folder" in page.statusLabel.text()
    assert "ERROR" in page.logView.toPlainText()


def test_play_this_scan_hands_it_to_the_session(page, qtbot, tmp_path):
    convert_scan(Scan.from_arrays(np.ones((2, 4, 4), np.float32)), tmp_path / "s", video=False)
    page.set_source(tmp_path / "s")
    wait_idle(page, qtbot)
    with qtbot.waitSignal(page.session.page_requested) as blocker:
        qtbot.mouseClick(page.playButton, Qt.LeftButton)
    assert blocker.args == ["player"] and page.session.scan is page.scan


def _png_scan(folder, n_frames=2):
    convert_scan(Scan.from_arrays(np.ones((n_frames, 4, 4), np.float32)), folder, video=False)
    return folder


def test_default_output_is_the_remembered_folder_else_home(page, qtbot, tmp_path, home):
    page.set_source(_png_scan(tmp_path / "first scan"))
    wait_idle(page, qtbot)
    assert page.outputEdit.text() == str(home / "utmr-converted" / "first_scan")
    exports = tmp_path / "exports"
    exports.mkdir()
    page.outputEdit.setText(str(exports / "mine"))
    page.convert()
    wait_idle(page, qtbot)
    assert (exports / "mine" / "manifest.json").is_file()
    page.set_source(_png_scan(tmp_path / "second"))
    wait_idle(page, qtbot)
    assert page.outputEdit.text() == str(exports / "second")  # where the last conversion went
    page.outputEdit.setText(str(tmp_path / "typed"))
    page.set_source(_png_scan(tmp_path / "third"))
    wait_idle(page, qtbot)
    assert page.outputEdit.text() == str(tmp_path / "typed")  # a folder the user typed is kept


def test_read_only_output_folder_is_refused_before_converting(page, qtbot, tmp_path):
    page.set_source(_png_scan(tmp_path / "scan"))
    wait_idle(page, qtbot)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        out = locked / "sub" / "out"
        page.outputEdit.setText(str(out))
        page.convert()  # no dialog (the fixture refuses them), no worker, no traceback
        assert not page.busy()
        text = page.statusLabel.text()
        assert "read-only" in text and str(locked) in text and "Traceback" not in text
        assert "not converted" in page.logView.toPlainText()
        assert not (locked / "sub").exists()
    finally:
        locked.chmod(0o755)


def test_output_problem_names_the_read_only_shared_data(kcl_series, tmp_path):
    problem = output_problem(kcl_series.parent / "kcl_tse_wire_converted")
    assert problem is not None and str(kcl_series.parent) in problem and "read-only" in problem
    assert output_problem(tmp_path / "new" / "deeper") is None
    (tmp_path / "file").write_text("x")
    assert "not a folder" in output_problem(tmp_path / "file")


def test_a_read_that_ends_before_start_returns_still_shows_its_header(page, qtbot, tmp_path, monkeypatch):
    # the worker thread may finish a tiny scan before the page's start call returns: its result
    # must still reach the page
    from utmr.gui import workers

    start = workers.Task.start

    def start_and_wait(task):
        start(task)
        task.wait()

    monkeypatch.setattr(workers.Task, "start", start_and_wait)
    page.set_source(_png_scan(tmp_path / "quick"))
    qtbot.waitUntil(lambda: page.scan is not None and not page.busy(), timeout=WAIT_MS)
    assert page.headerTable.rowCount() > 0
