"""The labeller's image never moves while labelling (pytest-qt, offscreen): whatever the state
banner, the file box or the status bar say, the image view keeps its place, size and image to
screen mapping, so points aimed at before a click land where they were aimed; the banner's
line breaking and eliding."""

import numpy as np
import pytest
from PyQt5.QtCore import QPoint, Qt
from PyQt5.QtTest import QTest
from PyQt5.QtWidgets import QApplication

from utmr.gui import dialogs
from utmr.labeler.banner import ELLIPSIS, wrap_lines
from utmr.labeler.recovery import DATA_DIR_ENV
from utmr.labeler.widget import run_standalone
from utmr.scan import Scan, Window

TARGETS = [(100.3, 120.7), (150.2, 160.6), (200.1, 90.4)]


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    """Recovery files in tmp_path; closing the window at the end discards (never a modal box)."""
    monkeypatch.setenv(DATA_DIR_ENV, str(tmp_path / "data"))
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)


def make_scan(n=4, size=320):
    frames = np.random.default_rng(2).uniform(0, 1000, (n, size, size)).astype(np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(0.9, 0.9), name="synthetic", window=Window(500, 1000))


def settle(qtbot):
    """Let every pending layout pass run (a layout request travels up one level per pass)."""
    qtbot.wait(20)


def placement(window, view):
    """Where the view is in the window, its size, and its image-to-viewport mapping."""
    t = view.viewportTransform()
    corner = view.mapTo(window, QPoint(0, 0))
    return (corner.x(), corner.y()), (view.width(), view.height()), (t.m11(), t.m22(), t.dx(), t.dy())


@pytest.fixture(params=[1500, 1100], ids=["wide", "narrow"])
def window(request, qtbot):
    win = run_standalone(make_scan(), None)
    qtbot.addWidget(win)
    win.resize(request.param, 900)
    win.show()
    qtbot.waitExposed(win)
    settle(qtbot)
    return win


def test_clicks_land_where_aimed_and_the_view_never_moves(window, qtbot, tmp_path, monkeypatch, screenshot_dir):
    labeler, view = window.labeler, window.labeler.view
    model, viewport = labeler.model, view.viewport()
    assert view.is_fitted() and "NOT LOOKED AT" in labeler.stateBanner.banner_text()
    placed = placement(window, view)
    width = window.width()
    window.grab().save(str(screenshot_dir / f"labeller_layout_{width}_before.png"))
    aimed = [view.image_to_widget(x, y).toPoint() for x, y in TARGETS]  # as the user sees the markers now
    for k, (pos, target) in enumerate(zip(aimed, TARGETS), start=1):
        QTest.mouseClick(viewport, Qt.LeftButton, Qt.NoModifier, pos)
        settle(qtbot)
        assert len(model.frame_points()) == k
        assert np.abs(model.frame_points()[-1] - target).max() <= 0.5, f"click {k} landed off its marker"
        assert placement(window, view) == placed, f"the view moved after click {k}"
    assert "checked: 3 points" in labeler.stateBanner.banner_text()

    labeler.set_predictor(lambda i: np.array([[60.0, 70.0], [250.0, 260.0]]), "fake")
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(tmp_path / ("a_rather_long_folder_name_" * 4) / "t.json"))
    steps = [
        (lambda: QTest.keyClick(view, Qt.Key_Right), "NOT LOOKED AT"),
        (lambda: QTest.keyClick(view, Qt.Key_P), "PREDICTED POINT(S) NOT CONFIRMED"),
        (lambda: QTest.keyClick(view, Qt.Key_Return), "checked: 2 points"),
        (lambda: QTest.keyClick(view, Qt.Key_Right), "NOT LOOKED AT"),
        (lambda: QTest.keyClick(view, Qt.Key_C), "checked: 2 points"),  # and a status bar message
        (lambda: QTest.keyClick(view, Qt.Key_E), "checked: nothing here"),
        (lambda: QTest.keyClick(view, Qt.Key_Z, Qt.ControlModifier), "checked: 2 points"),
        (labeler.save_as_dialog, "checked: 2 points"),  # the file box shows a long path now
    ]
    for step, (act, banner) in enumerate(steps):
        act()
        if labeler.prelabel_task is not None:
            with qtbot.waitSignal(labeler.prelabel_task.finished, timeout=10_000):
                pass
        settle(qtbot)
        assert banner in labeler.stateBanner.banner_text(), step
        assert placement(window, view) == placed, f"the view moved at step {step} ({banner})"
    assert window.statusBar().currentMessage().startswith("Labels saved to")
    model.go_to(0)
    settle(qtbot)
    assert placement(window, view) == placed
    for pos, target in zip(aimed, TARGETS):
        hit = model.nearest_point(*view.widget_to_image(pos), 0.5)
        assert hit is not None and np.abs(model.frame_points()[hit] - target).max() <= 0.5
    window.grab().save(str(screenshot_dir / f"labeller_layout_{width}_after.png"))


def test_banner_is_two_lines_high_whatever_its_text(window, qtbot):
    banner = window.labeler.stateBanner
    height = banner.height()
    assert height >= 2 * banner.fontMetrics().lineSpacing()
    for text in ("short", "word " * 200, "x" * 500):
        banner.set_banner_text(text)
        settle(qtbot)
        assert banner.height() == height and banner.toolTip() == text
        assert banner.text().count("\n") <= 1
        shown = banner.text().split("\n")
        assert all(banner.fontMetrics().horizontalAdvance(line) <= banner.contentsRect().width() for line in shown)


def test_wrap_lines_breaks_at_spaces_and_elides_the_last_line():
    advance = len  # one unit per character
    assert wrap_lines("", 10, advance) == []
    assert wrap_lines("aa bb cc", 5, advance) == ["aa bb", "cc"]
    assert wrap_lines("aa bb cc dd", 5, advance) == ["aa bb", "cc dd"]
    assert wrap_lines("aa bb cc dd ee", 5, advance) == ["aa bb", "cc d" + ELLIPSIS]
    assert wrap_lines("aa bb cc dd ee", 5, advance, max_lines=3) == ["aa bb", "cc dd", "ee"]
    assert wrap_lines("abcdefghij", 4, advance, max_lines=1) == ["abc" + ELLIPSIS]
    assert wrap_lines("abcdefghij x", 4, advance) == ["abc" + ELLIPSIS, "x"]
    assert wrap_lines("a b", 100, advance, max_lines=1) == ["a b"]
