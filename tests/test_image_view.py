"""ImageView: exact image coordinates at every zoom and scroll, zoom about the cursor, pan, box
drag, overlays. Real mouse, wheel and key events are sent to the view's viewport offscreen."""

import numpy as np
import pytest
from PyQt5.QtCore import QEvent, QObject, QPoint, QPointF, Qt
from PyQt5.QtGui import QWheelEvent, QMouseEvent
from PyQt5.QtTest import QTest
from PyQt5.QtWidgets import QApplication, QWidget

from utmr.gui.image_view import ImageView

ROWS, COLS = 280, 360


def coded_image(rows=ROWS, cols=COLS):
    """RGB image whose red channel is the column, green the row (mod 256), blue a flag."""
    image = np.zeros((rows, cols, 3), np.uint8)
    image[..., 0] = (np.arange(cols) % 256)[None, :]
    image[..., 1] = (np.arange(rows) % 256)[:, None]
    image[..., 2] = 77
    return image


@pytest.fixture
def view(qtbot):
    widget = ImageView()
    qtbot.addWidget(widget)
    widget.resize(300, 220)
    widget.show()
    qtbot.waitExposed(widget)
    widget.set_image(coded_image())
    return widget


def hand_image_xy(view, px, py):
    """Image coordinate of the centre of viewport pixel (px, py), computed by hand from the zoom
    and the scroll bars (valid when the image is larger than the viewport on both axes)."""
    z = view.zoom()
    return (
        (px + 0.5 + view.horizontalScrollBar().value()) / z - 0.5,
        (py + 0.5 + view.verticalScrollBar().value()) / z - 0.5,
    )


def send_move(widget, pos, buttons=Qt.NoButton, modifiers=Qt.NoModifier):
    event = QMouseEvent(
        QMouseEvent.MouseMove, QPointF(pos), widget.mapToGlobal(pos), Qt.NoButton, buttons, modifiers
    )
    QApplication.sendEvent(widget, event)


def send_wheel(widget, pos, steps, modifiers=Qt.ControlModifier):
    event = QWheelEvent(
        QPointF(pos),
        QPointF(widget.mapToGlobal(pos)),
        QPoint(0, 0),
        QPoint(0, int(120 * steps)),
        Qt.NoButton,
        modifiers,
        Qt.NoScrollPhase,
        False,
    )
    QApplication.sendEvent(widget, event)


@pytest.mark.parametrize("zoom, scroll", [(1.0, (0, 0)), (1.0, (17, 9)), (2.5, (0, 0)), (2.5, (131, 77)), (4.0, (403, 260))])
def test_pixel_under_cursor_is_the_pixel_drawn_there(view, zoom, scroll):
    view.set_zoom(zoom)
    view.scroll_to(*scroll)
    QApplication.processEvents()
    assert view.horizontalScrollBar().value() == min(scroll[0], view.horizontalScrollBar().maximum())
    grab = view.viewport().grab().toImage()
    checked = 0
    for px in range(0, view.viewport().width(), 3):
        for py in range(0, view.viewport().height(), 3):
            color = grab.pixelColor(px, py)
            if color.blue() != 77:
                continue
            x, y = view.widget_to_image(QPoint(px, py))
            if any(abs(v + 0.5 - round(v + 0.5)) < 1e-6 for v in (x, y)):
                continue  # the screen pixel's centre lies exactly on an image pixel edge
            col, row = view.pixel_index(x, y)
            assert (col % 256, row % 256) == (color.red(), color.green()), (px, py, x, y)
            checked += 1
    assert checked > 500


@pytest.mark.parametrize("zoom, scroll", [(1.0, (0, 0)), (1.0, (23, 41)), (2.5, (101, 57)), (4.0, (377, 233))])
def test_click_reports_the_image_coordinate_under_the_cursor(view, qtbot, zoom, scroll):
    view.set_zoom(zoom)
    view.scroll_to(*scroll)
    QApplication.processEvents()
    assert view.horizontalScrollBar().value() == scroll[0]
    assert view.verticalScrollBar().value() == scroll[1]
    clicks = []
    view.clicked.connect(lambda x, y, b, m: clicks.append((x, y, b, m)))
    visible = view.visible_image_rect()
    rng = np.random.default_rng(3)
    for _ in range(5):
        target = (
            rng.uniform(visible.left() + 2, visible.right() - 2),
            rng.uniform(visible.top() + 2, visible.bottom() - 2),
        )
        pos = view.image_to_widget(*target).toPoint()
        QTest.mouseClick(view.viewport(), Qt.LeftButton, Qt.NoModifier, pos)
        x, y, button, _ = clicks[-1]
        assert button == Qt.LeftButton
        hx, hy = hand_image_xy(view, pos.x(), pos.y())
        assert x == pytest.approx(hx, abs=1e-9) and y == pytest.approx(hy, abs=1e-9)
        assert abs(x - target[0]) <= 0.5 / zoom + 1e-9 and abs(y - target[1]) <= 0.5 / zoom + 1e-9


def test_small_image_at_zoom_one_is_centred_on_whole_pixels(view):
    view.set_image(coded_image(40, 50), keep_view=False)
    view.set_zoom(1.0)
    QApplication.processEvents()
    x0, y0 = view.widget_to_image(QPoint(0, 0))
    assert x0 == pytest.approx(round(x0)) and y0 == pytest.approx(round(y0))
    assert -x0 == pytest.approx((view.viewport().width() - 50) // 2)


def test_ctrl_wheel_zooms_about_the_cursor(view):
    view.set_zoom(2.0)
    pos = QPoint(120, 90)
    before = view.widget_to_image(pos)
    send_move(view.viewport(), pos)
    send_wheel(view.viewport(), pos, 1)
    assert view.zoom() == pytest.approx(2.5)
    after = view.widget_to_image(pos)
    assert np.hypot(after[0] - before[0], after[1] - before[1]) <= 1.0 / view.zoom()
    send_wheel(view.viewport(), pos, -2)
    assert view.zoom() == pytest.approx(2.5 / 1.25**2)


def test_plus_minus_keys_zoom_about_the_cursor_and_f_fits(view):
    view.set_zoom(1.5)
    pos = QPoint(200, 60)
    send_move(view.viewport(), pos)
    before = view.widget_to_image(pos)
    QTest.keyClick(view, Qt.Key_Plus)
    QTest.keyClick(view, Qt.Key_Plus)
    assert view.zoom() == pytest.approx(1.5 * 1.25**2)
    after = view.widget_to_image(pos)
    assert np.hypot(after[0] - before[0], after[1] - before[1]) <= 1.0 / view.zoom()
    QTest.keyClick(view, Qt.Key_Minus)
    assert view.zoom() == pytest.approx(1.5 * 1.25)
    assert not view.is_fitted()
    QTest.keyClick(view, Qt.Key_F)
    assert view.is_fitted()
    rect = view.visible_image_rect()
    assert rect.left() <= -0.5 and rect.right() >= COLS - 0.5 and rect.top() <= -0.5 and rect.bottom() >= ROWS - 0.5


def test_wheel_without_ctrl_scrolls(view):
    view.set_zoom(4.0)
    view.scroll_to(0, 100)
    send_wheel(view.viewport(), QPoint(50, 50), -1, Qt.NoModifier)
    assert view.zoom() == 4.0
    assert view.verticalScrollBar().value() > 100


def test_middle_drag_and_space_drag_pan_without_clicking(view):
    view.set_zoom(4.0)
    view.scroll_to(200, 200)
    clicks = []
    view.clicked.connect(lambda *a: clicks.append(a))
    vp = view.viewport()
    QTest.mousePress(vp, Qt.MiddleButton, Qt.NoModifier, QPoint(100, 100))
    send_move(vp, QPoint(130, 80), Qt.MiddleButton)
    QTest.mouseRelease(vp, Qt.MiddleButton, Qt.NoModifier, QPoint(130, 80))
    assert (view.horizontalScrollBar().value(), view.verticalScrollBar().value()) == (170, 220)
    QTest.keyPress(view, Qt.Key_Space)
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, QPoint(100, 100))
    send_move(vp, QPoint(90, 110), Qt.LeftButton)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, QPoint(90, 110))
    QTest.keyRelease(view, Qt.Key_Space)
    assert (view.horizontalScrollBar().value(), view.verticalScrollBar().value()) == (180, 210)
    assert clicks == []


def test_box_mode_emits_ordered_box_in_image_coordinates(view):
    view.set_zoom(2.0)
    view.scroll_to(10, 20)
    boxes = []
    view.box_dragged.connect(lambda *b: boxes.append(b))
    view.set_box_mode(True)
    vp = view.viewport()
    start, end = QPoint(150, 120), QPoint(90, 60)
    QTest.mousePress(vp, Qt.LeftButton, Qt.NoModifier, start)
    send_move(vp, QPoint(120, 90), Qt.LeftButton)
    send_move(vp, end, Qt.LeftButton)
    QTest.mouseRelease(vp, Qt.LeftButton, Qt.NoModifier, end)
    (x0, y0, x1, y1), = boxes
    ex0, ey0 = hand_image_xy(view, end.x(), end.y())
    ex1, ey1 = hand_image_xy(view, start.x(), start.y())
    assert (x0, y0, x1, y1) == pytest.approx((ex0, ey0, ex1, ey1))
    assert view.layer_names() == []


def test_set_image_keeps_view_and_refits_on_new_size(view):
    view.set_zoom(3.0)
    view.scroll_to(50, 60)
    view.set_image(coded_image()[::-1].copy())
    assert view.zoom() == 3.0
    assert (view.horizontalScrollBar().value(), view.verticalScrollBar().value()) == (50, 60)
    view.set_image(coded_image(100, 100))
    assert view.is_fitted()
    with pytest.raises(TypeError):
        view.set_image(np.zeros((10, 10), np.float32))
    with pytest.raises(ValueError):
        view.set_image(np.zeros((10, 10, 2), np.uint8))


def test_set_image_references_the_callers_array(view):
    gray = np.zeros((ROWS, COLS), np.uint8)
    view.set_image(gray)
    assert view.image() is gray


def test_point_overlay_is_drawn_on_its_pixel_at_zoom_four(view):
    view.set_image(np.zeros((ROWS, COLS), np.uint8), keep_view=False)
    view.set_zoom(4.0)
    view.scroll_to(100, 80)
    target = (47.25, 31.75)
    view.add_points([target], layer="marks", color=(255, 0, 0), shape="plus", size_px=21, width_px=1)
    QApplication.processEvents()
    grab = view.viewport().grab().toImage()
    reds = [
        (px, py)
        for px in range(grab.width())
        for py in range(grab.height())
        if grab.pixelColor(px, py).red() > 100
    ]
    assert len(reds) > 20
    cx, cy = np.median(np.array(reds), axis=0)
    x, y = view.widget_to_image(QPoint(int(cx), int(cy)))
    assert abs(x - target[0]) <= 1.0 / 4 and abs(y - target[1]) <= 1.0 / 4
    view.clear_layer("marks")
    assert view.layer_items("marks") == []


def test_polyline_and_box_overlays_and_layer_visibility(view):
    lines = view.add_polyline([[0, 0], [10, 5], [20, 0]], layer="wire", segment_colors=[(255, 0, 0), (0, 255, 0)])
    assert len(lines) == 2
    boxes = view.add_boxes([[1, 2, 5, 9], [3, 3, 4, 4]], layer="wire", color="cyan")
    assert boxes[0].rect().topLeft() == QPointF(1, 2)
    view.set_layer_visible("wire", False)
    assert not any(item.isVisible() for item in view.layer_items("wire"))
    hidden = view.add_points([[5, 5]], layer="wire")
    assert not hidden[0].isVisible()
    view.clear_overlays()
    assert view.layer_names() == []
    with pytest.raises(ValueError):
        view.add_points([[1, 1], [2, 2]], color=["red"])


def test_arrow_keys_reach_the_parent(qtbot):
    class Parent(QWidget):
        def __init__(self):
            super().__init__()
            self.keys = []
            self.view = ImageView(self)

        def keyPressEvent(self, event):
            self.keys.append(event.key())

    parent = Parent()
    qtbot.addWidget(parent)
    parent.resize(200, 200)
    parent.show()
    parent.view.set_image(coded_image())
    QTest.keyClick(parent.view, Qt.Key_Right)
    QTest.keyClick(parent.view, Qt.Key_Delete)
    assert parent.keys == [Qt.Key_Right, Qt.Key_Delete]


def test_cursor_moved_reports_image_coordinates(view):
    view.set_zoom(2.5)
    view.scroll_to(40, 30)
    moves = []
    view.cursor_moved.connect(lambda x, y: moves.append((x, y)))
    send_move(view.viewport(), QPoint(77, 66))
    assert moves[-1] == pytest.approx(hand_image_xy(view, 77, 66))


class ResizeFuse(QObject):
    """Counts the viewport's resize events; past ``limit`` in a row it switches the view's scroll
    bars off (recording the size) so that a view that would toggle them for ever fails the test
    instead of hanging it."""

    def __init__(self, view, limit=40):
        super().__init__(view)
        self.view, self.limit, self.count, self.blown = view, limit, 0, []
        view.viewport().installEventFilter(self)

    def eventFilter(self, obj, event):
        if event.type() == QEvent.Resize:
            self.count += 1
            if self.count == self.limit:
                self.blown.append((self.view.width(), self.view.height()))
                self.view.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
                self.view.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        return False

    def rearm(self):
        self.count = 0
        self.view.setHorizontalScrollBarPolicy(Qt.ScrollBarAsNeeded)
        self.view.setVerticalScrollBarPolicy(Qt.ScrollBarAsNeeded)


# With a 320 x 320 image the scroll bars of a fitted view used to toggle for ever at these sizes
# (the scene rect's padding was taken from the current viewport, which a scroll bar shrinks).
USED_TO_OSCILLATE = [(150, 194), (120, 124), (121, 175), (122, 220), (120, 292), (121, 391)]
SIZES = USED_TO_OSCILLATE + [(w, h) for w in range(120, 480, 29) for h in (123, 201, 302, 399)]


@pytest.mark.parametrize("shape", [(320, 320), (280, 360), (40, 60)])
def test_fitted_view_settles_at_every_size_without_scroll_bars(qtbot, shape):
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    qtbot.waitExposed(view)
    fuse = ResizeFuse(view)
    fits = []
    view.zoom_changed.connect(fits.append)
    view.set_image(np.zeros(shape, np.uint8))
    restless, with_bars, cut = [], [], []
    for width, height in SIZES:
        fuse.rearm()
        view.resize(width, height)
        qtbot.wait(2)
        fuse.count, fits[:] = 0, []
        qtbot.wait(15)
        if fuse.count or fits:
            restless.append((width, height, fuse.count, len(fits)))
        assert view.is_fitted()
        if view.horizontalScrollBar().isVisible() or view.verticalScrollBar().isVisible():
            with_bars.append((width, height))
        shown = view.visible_image_rect()
        if not (shown.left() <= -0.5 and shown.top() <= -0.5
                and shown.right() >= shape[1] - 0.5 and shown.bottom() >= shape[0] - 0.5):
            cut.append((width, height))
    assert fuse.blown == [] and restless == []
    assert with_bars == []
    assert cut == [], "a fitted view must show the whole image"


@pytest.mark.parametrize("zoom", [0.5, 1.1, 2.0])
def test_zoomed_view_settles_at_every_size(qtbot, zoom):
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    qtbot.waitExposed(view)
    fuse = ResizeFuse(view)
    view.set_image(np.zeros((320, 320), np.uint8))
    view.set_zoom(zoom)
    for width, height in SIZES:
        fuse.rearm()
        view.resize(width, height)
        qtbot.wait(2)
        fuse.count = 0
        qtbot.wait(15)
        assert fuse.count == 0, (width, height)
        needs_h = 320 * zoom > view.maximumViewportSize().width()
        assert not needs_h or view.horizontalScrollBar().isVisible()
    assert fuse.blown == []
