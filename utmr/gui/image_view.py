"""The zoomable image view every page of the workbench uses.

:class:`ImageView` shows one uint8 frame (gray ``(rows, cols)`` or RGB ``(rows, cols, 3)``) of
the scan's native matrix and speaks image coordinates everywhere (FORMATS.md): ``x`` is the
column, ``y`` the row, the centre of the top-left pixel is ``(0.0, 0.0)``, so pixel ``i`` covers
``[i - 0.5, i + 0.5]``. The scene is in image coordinates (the pixmap is offset by -0.5), so
overlay items drawn in the scene stay on their pixels at every zoom and scroll position.

A mouse position is a viewport pixel; the view maps the *centre* of that screen pixel, so the
image coordinate reported for a click is the point of the image drawn under the cursor's pixel.

Interaction
    Ctrl+wheel, ``+``/``=`` and ``-``: zoom about the cursor (the view centre if the cursor is
    elsewhere). ``F``: fit to window (kept on resize until the next zoom). ``1``: 100 %.
    Middle-button drag or Space + left drag: pan. Wheel without Ctrl and the scroll bars: scroll.
    Other keys (arrows, Delete, ...) are left to the parent widget.

Signals (coordinates are image pixels, sub-pixel floats; ``button``/``buttons`` are
``int(Qt.MouseButton)``, ``modifiers`` is ``int(Qt.KeyboardModifiers)``)
    ``clicked(x, y, button, modifiers)``: press and release within a few screen pixels, at the
    press position. ``pressed``/``released(x, y, button, modifiers)`` and
    ``dragged(x, y, buttons, modifiers)`` for editors (not emitted while panning or box-dragging).
    ``cursor_moved(x, y)`` on every mouse move over the viewport, ``cursor_left()`` when it
    leaves. ``box_dragged(x0, y0, x1, y1)`` after a left drag in box mode
    (:meth:`set_box_mode`), with ``x0 <= x1`` and ``y0 <= y1``. ``zoom_changed(factor)``.

Overlays
    :meth:`add_points`, :meth:`add_polyline`, :meth:`add_boxes` and :meth:`add_item` put items
    into named layers; :meth:`clear_layer` empties one. Markers keep their screen size (px) at
    every zoom; lines use cosmetic pens (width in screen px).

Mapping helpers: :meth:`widget_to_image` and :meth:`image_to_widget` (viewport coordinates, as
mouse events on ``view.viewport()``), :meth:`pixel_index`, :meth:`zoom`, :meth:`set_zoom`,
:meth:`fit_to_window`, :meth:`center_on`.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
from PyQt5.QtCore import QPoint, QPointF, QRectF, Qt, pyqtSignal
from PyQt5.QtGui import (
    QBrush,
    QColor,
    QImage,
    QPainter,
    QPainterPath,
    QPen,
    QPixmap,
    QTransform,
)
from PyQt5.QtWidgets import (
    QFrame,
    QGraphicsItem,
    QGraphicsLineItem,
    QGraphicsPathItem,
    QGraphicsPixmapItem,
    QGraphicsRectItem,
    QGraphicsScene,
    QGraphicsSimpleTextItem,
    QGraphicsView,
    QStyle,
)

MIN_ZOOM = 0.05
MAX_ZOOM = 64.0
ZOOM_STEP = 1.25
CLICK_TOLERANCE_PX = 4
SHAPES = ("circle", "cross", "plus", "square", "diamond")
_EDGE_EPS = 1e-6
"""Screen px by which a padded scene rect starts before its padding (see ``_update_scene_rect``)."""


def to_qcolor(color) -> QColor:
    """A :class:`QColor` from a QColor, a name (``"red"``, ``"#ff8000"``) or an RGB(A) tuple 0..255."""
    if isinstance(color, QColor):
        return QColor(color)
    if isinstance(color, str):
        qcolor = QColor(color)
        if not qcolor.isValid():
            raise ValueError(f"unknown colour name {color!r}")
        return qcolor
    values = [int(v) for v in color]
    if len(values) not in (3, 4):
        raise ValueError(f"colour must be RGB or RGBA, got {color!r}")
    return QColor(*values)


def array_to_qimage(image: np.ndarray) -> tuple[QImage, np.ndarray]:
    """Wrap a uint8 gray ``(rows, cols)``, RGB or RGBA ``(rows, cols, 3|4)`` array as a QImage.

    The QImage shares the array's memory (no copy unless the array is not C-contiguous); the
    returned array is the buffer and must outlive the QImage.
    """
    array = np.asarray(image)
    if array.dtype != np.uint8:
        raise TypeError(f"image must be uint8, got {array.dtype}")
    if array.ndim == 2:
        fmt = QImage.Format_Grayscale8
    elif array.ndim == 3 and array.shape[2] == 3:
        fmt = QImage.Format_RGB888
    elif array.ndim == 3 and array.shape[2] == 4:
        fmt = QImage.Format_RGBA8888
    else:
        raise ValueError(f"image must be (rows, cols) or (rows, cols, 3|4), got shape {array.shape}")
    array = np.ascontiguousarray(array)
    rows, cols = array.shape[:2]
    qimage = QImage(array.data, cols, rows, array.strides[0], fmt)
    return qimage, array


def _marker_path(shape: str, size_px: float) -> QPainterPath:
    r = size_px / 2.0
    path = QPainterPath()
    if shape == "circle":
        path.addEllipse(QPointF(0.0, 0.0), r, r)
    elif shape == "square":
        path.addRect(QRectF(-r, -r, 2 * r, 2 * r))
    elif shape == "diamond":
        path.moveTo(0, -r)
        path.lineTo(r, 0)
        path.lineTo(0, r)
        path.lineTo(-r, 0)
        path.closeSubpath()
    elif shape == "cross":
        path.moveTo(-r, -r)
        path.lineTo(r, r)
        path.moveTo(-r, r)
        path.lineTo(r, -r)
    elif shape == "plus":
        path.moveTo(-r, 0)
        path.lineTo(r, 0)
        path.moveTo(0, -r)
        path.lineTo(0, r)
    else:
        raise ValueError(f"unknown marker shape {shape!r}; choose one of {', '.join(SHAPES)}")
    return path


def _pen(color, width_px: float, dashed: bool) -> QPen:
    pen = QPen(to_qcolor(color))
    pen.setWidthF(float(width_px))
    pen.setCosmetic(True)
    if dashed:
        pen.setStyle(Qt.DashLine)
    return pen


def _colors(color, n: int) -> list[QColor]:
    """One colour for all ``n`` items, or a sequence of ``n`` colours."""
    if isinstance(color, (QColor, str)):
        return [to_qcolor(color)] * n
    items = list(color)
    if items and not isinstance(items[0], (QColor, str, Sequence, np.ndarray)):
        return [to_qcolor(items)] * n
    if len(items) != n:
        raise ValueError(f"expected one colour or {n} colours, got {len(items)}")
    return [to_qcolor(c) for c in items]


class ImageView(QGraphicsView):
    """A zoomable, pannable view of one image in image coordinates (see the module docstring)."""

    clicked = pyqtSignal(float, float, int, int)
    pressed = pyqtSignal(float, float, int, int)
    dragged = pyqtSignal(float, float, int, int)
    released = pyqtSignal(float, float, int, int)
    cursor_moved = pyqtSignal(float, float)
    cursor_left = pyqtSignal()
    box_dragged = pyqtSignal(float, float, float, float)
    zoom_changed = pyqtSignal(float)

    def __init__(self, parent=None):
        super().__init__(parent)
        self._scene = QGraphicsScene(self)
        self.setScene(self._scene)
        self._pixmap_item = QGraphicsPixmapItem()
        self._pixmap_item.setOffset(-0.5, -0.5)
        self._pixmap_item.setTransformationMode(Qt.FastTransformation)
        self._pixmap_item.setZValue(-1000)
        self._scene.addItem(self._pixmap_item)
        self._image: np.ndarray | None = None
        self._layers: dict[str, list[QGraphicsItem]] = {}
        self._hidden_layers: set[str] = set()
        self._fit_mode = True
        self._box_mode = False
        self._box_item: QGraphicsRectItem | None = None
        self._box_start: tuple[float, float] | None = None
        self._pan_last: QPoint | None = None
        self._space_down = False
        self._press: tuple[QPoint, int] | None = None
        self._last_mouse: QPointF | None = None
        self._zoom_anchor: tuple[QPointF, QPointF] | None = None

        self.setTransformationAnchor(QGraphicsView.NoAnchor)
        self.setResizeAnchor(QGraphicsView.NoAnchor)
        self.setAlignment(Qt.AlignLeft | Qt.AlignTop)
        self.setRenderHint(QPainter.Antialiasing, True)
        self.setRenderHint(QPainter.SmoothPixmapTransform, False)
        self.setDragMode(QGraphicsView.NoDrag)
        self.setViewportUpdateMode(QGraphicsView.FullViewportUpdate)
        self.setBackgroundBrush(QBrush(QColor(32, 32, 32)))
        self.setFrameShape(QFrame.NoFrame)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAsNeeded)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarAsNeeded)
        self.setFocusPolicy(Qt.StrongFocus)
        self.setMouseTracking(True)
        self.viewport().setMouseTracking(True)

    # -----------------------------------------------------------------------------------------
    # Image

    def set_image(self, image: np.ndarray | None, keep_view: bool = True) -> None:
        """Show ``image`` (uint8 gray or RGB/RGBA, native matrix); ``None`` clears the view.

        With ``keep_view`` the zoom and scroll position stay when the size is unchanged (as
        during playback); otherwise, or for a new size, the image is fitted to the window.
        The pixmap item is reused; the array is referenced, not copied, for :meth:`image`.
        """
        if image is None:
            self._image = None
            self._pixmap_item.setPixmap(QPixmap())
            return
        qimage, array = array_to_qimage(image)
        new_size = self._image is None or self._image.shape[:2] != array.shape[:2]
        self._pixmap_item.setPixmap(QPixmap.fromImage(qimage))
        self._image = array
        if new_size:
            self._update_scene_rect()
        if new_size or not keep_view:
            self.fit_to_window()

    def image(self) -> np.ndarray | None:
        """The array shown (the caller's array when it was C-contiguous uint8)."""
        return self._image

    def image_size(self) -> tuple[int, int] | None:
        """``(width, height)`` of the image shown, or None."""
        if self._image is None:
            return None
        rows, cols = self._image.shape[:2]
        return int(cols), int(rows)

    def pixel_index(self, x: float, y: float) -> tuple[int, int] | None:
        """``(col, row)`` of the pixel containing image point ``(x, y)``, or None outside the image.

        Pixel ``i`` is taken as ``(i - 0.5, i + 0.5]``: a point exactly on an edge belongs to the
        lower pixel, as Qt draws it.
        """
        size = self.image_size()
        if size is None:
            return None
        col, row = int(np.ceil(x + 0.5)) - 1, int(np.ceil(y + 0.5)) - 1
        if 0 <= col < size[0] and 0 <= row < size[1]:
            return col, row
        return None

    # -----------------------------------------------------------------------------------------
    # Coordinates

    def widget_to_image(self, pos) -> tuple[float, float]:
        """Image ``(x, y)`` shown at the centre of viewport pixel ``pos`` (QPoint/QPointF/tuple)."""
        px, py = (pos.x(), pos.y()) if hasattr(pos, "x") else pos
        inverse, _ = self.viewportTransform().inverted()
        point = inverse.map(QPointF(float(px) + 0.5, float(py) + 0.5))
        return point.x(), point.y()

    def image_to_widget(self, x: float, y: float) -> QPointF:
        """Viewport position whose pixel centre shows image point ``(x, y)`` (inverse of
        :meth:`widget_to_image`); round it to a QPoint to send a mouse event there."""
        point = self.viewportTransform().map(QPointF(float(x), float(y)))
        return QPointF(point.x() - 0.5, point.y() - 0.5)

    def image_to_screen_distance(self, distance_px: float) -> float:
        """A distance in image pixels as screen pixels at the current zoom."""
        return float(distance_px) * self.zoom()

    def screen_to_image_distance(self, distance_px: float) -> float:
        """A distance in screen pixels as image pixels at the current zoom (for hit tests)."""
        return float(distance_px) / self.zoom()

    def visible_image_rect(self) -> QRectF:
        """The part of the image plane (image coordinates) visible in the viewport."""
        inverse, _ = self.viewportTransform().inverted()
        return inverse.mapRect(QRectF(self.viewport().rect()))

    # -----------------------------------------------------------------------------------------
    # Zoom and scroll

    def zoom(self) -> float:
        """Screen pixels per image pixel."""
        return float(self.transform().m11())

    def set_zoom(self, factor: float, anchor: tuple[float, float] | None = None) -> None:
        """Zoom to ``factor`` screen px per image px, keeping image point ``anchor`` (default:
        the point at the view centre) where it is on screen."""
        if anchor is None:
            center = QPointF(self.viewport().width() / 2.0, self.viewport().height() / 2.0)
        else:
            center = self.viewportTransform().map(QPointF(float(anchor[0]), float(anchor[1])))
        self._zoom_about(factor, center)

    def zoom_by(self, step: float, viewport_pos: QPointF | None = None) -> None:
        """Multiply the zoom by ``step`` about ``viewport_pos`` (default: the cursor if over the
        view, else the view centre)."""
        if viewport_pos is None:
            viewport_pos = self._last_mouse or QPointF(
                self.viewport().width() / 2.0, self.viewport().height() / 2.0
            )
        self._zoom_about(self.zoom() * step, viewport_pos)

    def _zoom_about(self, factor: float, viewport_pos: QPointF) -> None:
        factor = float(min(MAX_ZOOM, max(MIN_ZOOM, factor)))
        viewport_pos = QPointF(viewport_pos)
        inverse, _ = self.viewportTransform().inverted()
        anchor = inverse.map(viewport_pos)
        if self._zoom_anchor is not None and self._zoom_anchor[0] == viewport_pos:
            kept = self._zoom_anchor[1]
            shown = self.viewportTransform().map(kept)
            if abs(shown.x() - viewport_pos.x()) <= 1.0 and abs(shown.y() - viewport_pos.y()) <= 1.0:
                anchor = kept  # repeated steps about one position: no drift from scroll rounding
        self._zoom_anchor = (viewport_pos, anchor)
        self._fit_mode = False
        self._apply_zoom(factor)
        moved = self.viewportTransform().map(anchor)
        hbar, vbar = self.horizontalScrollBar(), self.verticalScrollBar()
        hbar.setValue(hbar.value() + int(round(moved.x() - viewport_pos.x())))
        vbar.setValue(vbar.value() + int(round(moved.y() - viewport_pos.y())))
        self.zoom_changed.emit(factor)

    def _apply_zoom(self, factor: float) -> None:
        """Scale by ``factor`` so that pixel edges fall on screen-pixel edges at integer zooms.

        The translation of ``factor / 2`` makes a viewport x equal ``(x + 0.5) * factor`` minus
        an integer scroll offset, and the scene rect is padded by whole screen pixels to centre a
        small image; a centring by a fractional offset would put screen-pixel centres on image
        pixel edges at zoom 1 and make the pixel under the cursor ambiguous.
        """
        self.setTransform(QTransform(factor, 0.0, 0.0, factor, 0.5 * factor, 0.5 * factor))
        self._update_scene_rect()

    def _update_scene_rect(self) -> None:
        """Pad the scene rect by whole screen pixels so that an image smaller than the viewport
        is centred, without letting the padding bring up a scroll bar.

        The padding depends only on the zoom and :meth:`maximumViewportSize` (the viewport
        without scroll bars), never on the current viewport: a padding taken from the current
        viewport changes when a scroll bar appears or goes, which resizes the viewport, which
        changes the padding again, so at some sizes the bars toggled for ever. The scroll bars
        the unpadded image needs are predicted with QGraphicsView's own rule, the padding fills
        what is left, and the padded rect ends half a screen pixel short of the viewport's edge
        so that rounding in Qt's mapping never makes it overflow. Qt truncates the centring
        indent to whole pixels toward zero, so the rect starts a hair (:data:`_EDGE_EPS` screen
        px) before the padding: an indent of 0.9999999 px would otherwise become 0.
        """
        size = self.image_size()
        if size is None:
            return
        factor = self.zoom()
        shown = self.transform().mapRect(QRectF(-0.5, -0.5, size[0], size[1]))
        width, height = self._viewport_space(shown.width(), shown.height())
        pad_x = max(0, (width - int(np.ceil(shown.width()))) // 2)
        pad_y = max(0, (height - int(np.ceil(shown.height()))) // 2)
        lead_x = pad_x + _EDGE_EPS if pad_x else 0.0
        lead_y = pad_y + _EDGE_EPS if pad_y else 0.0
        tail_x = pad_x - 0.5 if pad_x else 0.0
        tail_y = pad_y - 0.5 if pad_y else 0.0
        rect = QRectF(
            -0.5 - lead_x / factor,
            -0.5 - lead_y / factor,
            size[0] + (lead_x + tail_x) / factor,
            size[1] + (lead_y + tail_y) / factor,
        )
        if rect != self.sceneRect():
            self.setSceneRect(rect)

    def _viewport_space(self, content_width: float, content_height: float) -> tuple[int, int]:
        """``(width, height)`` of the viewport once the scroll bars that content of this size
        (screen px) needs are shown, by QGraphicsView's rule for "as needed" bars."""
        available = self.maximumViewportSize()
        width, height = available.width(), available.height()
        extent = self.style().pixelMetric(QStyle.PM_ScrollBarExtent, None, self)
        if self.style().styleHint(QStyle.SH_ScrollView_FrameOnlyAroundContents, None, self):
            extent += 2 * self.frameWidth()
        h_as_needed = self.horizontalScrollBarPolicy() == Qt.ScrollBarAsNeeded
        v_as_needed = self.verticalScrollBarPolicy() == Qt.ScrollBarAsNeeded
        h_bar = h_as_needed and content_width > width
        v_bar = v_as_needed and content_height > height
        if h_bar and v_as_needed and content_height > height - extent:
            v_bar = True
        if v_bar and h_as_needed and content_width > width - extent:
            h_bar = True
        return width - (extent if v_bar else 0), height - (extent if h_bar else 0)

    def fit_to_window(self) -> None:
        """Fit the whole image in the window; the fit is kept on resize until the next zoom."""
        size = self.image_size()
        if size is None:
            return
        available = self.maximumViewportSize()
        factor = min((available.width() - 2) / size[0], (available.height() - 2) / size[1])
        factor = float(min(MAX_ZOOM, max(MIN_ZOOM, factor)))
        self._apply_zoom(factor)
        self.centerOn(QPointF((size[0] - 1) / 2.0, (size[1] - 1) / 2.0))
        self._fit_mode = True
        self.zoom_changed.emit(factor)

    def is_fitted(self) -> bool:
        """True while the view follows the window size (after :meth:`fit_to_window`)."""
        return self._fit_mode

    def center_on(self, x: float, y: float) -> None:
        """Scroll so that image point ``(x, y)`` is at the view centre (as far as scrolling allows)."""
        self.centerOn(QPointF(float(x), float(y)))

    def scroll_to(self, h: int, v: int) -> None:
        """Set the scroll bars to ``h`` and ``v`` (clamped to their ranges)."""
        self.horizontalScrollBar().setValue(int(h))
        self.verticalScrollBar().setValue(int(v))

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        if self._fit_mode:
            self.fit_to_window()
        else:
            self._update_scene_rect()

    # -----------------------------------------------------------------------------------------
    # Box mode

    def set_box_mode(self, on: bool) -> None:
        """In box mode a left drag draws a rectangle and emits ``box_dragged`` on release
        (clicks are still emitted for a press and release without movement)."""
        self._box_mode = bool(on)
        self.viewport().setCursor(Qt.CrossCursor if on else Qt.ArrowCursor)

    def box_mode(self) -> bool:
        return self._box_mode

    # -----------------------------------------------------------------------------------------
    # Overlays

    def add_item(self, item: QGraphicsItem, layer: str = "overlay") -> QGraphicsItem:
        """Add any QGraphicsItem (in image coordinates) to ``layer``; returns it."""
        item.setVisible(layer not in self._hidden_layers)
        self._scene.addItem(item)
        self._layers.setdefault(layer, []).append(item)
        return item

    def add_points(
        self,
        xy,
        *,
        layer: str = "points",
        color="red",
        shape: str = "circle",
        size_px: float = 10.0,
        width_px: float = 1.5,
        filled: bool = False,
        dashed: bool = False,
        labels: Iterable[str] | None = None,
        z: float = 10.0,
    ) -> list[QGraphicsItem]:
        """Markers at image points ``xy`` (``(k, 2)`` [x, y]); ``color`` one colour or ``k``.

        ``size_px`` is the marker's diameter on screen, whatever the zoom. ``labels`` adds a
        text beside each marker.
        """
        points = np.asarray(xy, dtype=float).reshape(-1, 2)
        colors = _colors(color, len(points))
        path = _marker_path(shape, size_px)
        label_list = list(labels) if labels is not None else None
        items: list[QGraphicsItem] = []
        for j, (x, y) in enumerate(points):
            item = QGraphicsPathItem(path)
            item.setFlag(QGraphicsItem.ItemIgnoresTransformations, True)
            item.setPen(_pen(colors[j], width_px, dashed))
            if filled and shape in ("circle", "square", "diamond"):
                fill = QColor(colors[j])
                fill.setAlpha(110)
                item.setBrush(QBrush(fill))
            item.setPos(QPointF(float(x), float(y)))
            item.setZValue(z)
            if label_list is not None and j < len(label_list):
                text = QGraphicsSimpleTextItem(str(label_list[j]), item)
                text.setBrush(QBrush(colors[j]))
                text.setPen(QPen(QColor(0, 0, 0, 200), 0.6))
                font = text.font()
                font.setBold(True)
                text.setFont(font)
                text.setPos(size_px / 2.0 + 2.0, -size_px / 2.0 - 12.0)
            items.append(self.add_item(item, layer))
        return items

    def add_polyline(
        self,
        xy,
        *,
        layer: str = "lines",
        color="yellow",
        width_px: float = 1.5,
        closed: bool = False,
        dashed: bool = False,
        segment_colors=None,
        z: float = 5.0,
    ) -> list[QGraphicsItem]:
        """A polyline through image points ``xy`` (``(k, 2)``). ``segment_colors`` (``k - 1``
        colours) draws each segment in its own colour, e.g. risk colours along the wire."""
        points = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(points) < 2:
            return []
        items: list[QGraphicsItem] = []
        if segment_colors is not None:
            colors = _colors(segment_colors, len(points) - 1)
            for j in range(len(points) - 1):
                (x0, y0), (x1, y1) = points[j], points[j + 1]
                line = QGraphicsLineItem(x0, y0, x1, y1)
                line.setPen(_pen(colors[j], width_px, dashed))
                line.setZValue(z)
                items.append(self.add_item(line, layer))
            return items
        path = QPainterPath(QPointF(*points[0]))
        for x, y in points[1:]:
            path.lineTo(float(x), float(y))
        if closed:
            path.closeSubpath()
        item = QGraphicsPathItem(path)
        item.setPen(_pen(color, width_px, dashed))
        item.setZValue(z)
        items.append(self.add_item(item, layer))
        return items

    def add_boxes(
        self,
        boxes,
        *,
        layer: str = "boxes",
        color="cyan",
        width_px: float = 1.5,
        dashed: bool = False,
        z: float = 5.0,
    ) -> list[QGraphicsItem]:
        """Rectangles ``(k, 4)`` ``[x0, y0, x1, y1]`` in image coordinates (corners, not pixel
        indices: the box around pixels ``i..j`` is ``[i - 0.5, j + 0.5]``)."""
        array = np.asarray(boxes, dtype=float).reshape(-1, 4)
        colors = _colors(color, len(array))
        items: list[QGraphicsItem] = []
        for j, (x0, y0, x1, y1) in enumerate(array):
            rect = QGraphicsRectItem(QRectF(QPointF(x0, y0), QPointF(x1, y1)).normalized())
            rect.setPen(_pen(colors[j], width_px, dashed))
            rect.setZValue(z)
            items.append(self.add_item(rect, layer))
        return items

    def clear_layer(self, layer: str) -> None:
        """Remove every item of ``layer``."""
        for item in self._layers.pop(layer, []):
            self._scene.removeItem(item)

    def clear_overlays(self) -> None:
        """Remove every overlay item of every layer."""
        for layer in list(self._layers):
            self.clear_layer(layer)

    def layer_items(self, layer: str) -> list[QGraphicsItem]:
        return list(self._layers.get(layer, []))

    def layer_names(self) -> list[str]:
        return list(self._layers)

    def set_layer_visible(self, layer: str, visible: bool) -> None:
        """Show or hide a layer (remembered for items added to it later)."""
        if visible:
            self._hidden_layers.discard(layer)
        else:
            self._hidden_layers.add(layer)
        for item in self._layers.get(layer, []):
            item.setVisible(visible)

    # -----------------------------------------------------------------------------------------
    # Events

    def _event_image_xy(self, event) -> tuple[float, float]:
        return self.widget_to_image(event.pos())

    def mousePressEvent(self, event) -> None:
        button = event.button()
        self.setFocus(Qt.MouseFocusReason)
        if button == Qt.MiddleButton or (button == Qt.LeftButton and self._space_down):
            self._pan_last = event.pos()
            self.viewport().setCursor(Qt.ClosedHandCursor)
            event.accept()
            return
        x, y = self._event_image_xy(event)
        self._press = (event.pos(), int(button))
        if button == Qt.LeftButton and self._box_mode:
            self._box_start = (x, y)
            event.accept()
            return
        self.pressed.emit(x, y, int(button), int(event.modifiers()))
        event.accept()

    def mouseMoveEvent(self, event) -> None:
        self._last_mouse = QPointF(event.pos())
        x, y = self._event_image_xy(event)
        if self._pan_last is not None:
            delta = event.pos() - self._pan_last
            self._pan_last = event.pos()
            hbar, vbar = self.horizontalScrollBar(), self.verticalScrollBar()
            hbar.setValue(hbar.value() - delta.x())
            vbar.setValue(vbar.value() - delta.y())
        elif self._box_start is not None:
            self._update_box(x, y)
        elif self._press is not None and event.buttons() != Qt.NoButton:
            self.dragged.emit(x, y, int(event.buttons()), int(event.modifiers()))
        self.cursor_moved.emit(x, y)
        event.accept()

    def mouseReleaseEvent(self, event) -> None:
        button = event.button()
        if self._pan_last is not None and button in (Qt.MiddleButton, Qt.LeftButton):
            self._pan_last = None
            self.viewport().setCursor(
                Qt.OpenHandCursor if self._space_down else (Qt.CrossCursor if self._box_mode else Qt.ArrowCursor)
            )
            event.accept()
            return
        press, self._press = self._press, None
        x, y = self._event_image_xy(event)
        near = press is not None and press[1] == int(button) and (
            (event.pos() - press[0]).manhattanLength() <= CLICK_TOLERANCE_PX
        )
        mods = int(event.modifiers())
        if self._box_start is not None and button == Qt.LeftButton:
            (x0, y0), self._box_start = self._box_start, None
            self._remove_box()
            if near:
                self.clicked.emit(*self.widget_to_image(press[0]), int(button), mods)
            else:
                self.box_dragged.emit(min(x0, x), min(y0, y), max(x0, x), max(y0, y))
            event.accept()
            return
        self.released.emit(x, y, int(button), mods)
        if near:
            px, py = self.widget_to_image(press[0])
            self.clicked.emit(px, py, int(button), mods)
        event.accept()

    def mouseDoubleClickEvent(self, event) -> None:
        self.mousePressEvent(event)

    def leaveEvent(self, event) -> None:
        self._last_mouse = None
        self.cursor_left.emit()
        super().leaveEvent(event)

    def wheelEvent(self, event) -> None:
        if event.modifiers() & Qt.ControlModifier:
            steps = event.angleDelta().y() / 120.0
            if steps:
                self.zoom_by(ZOOM_STEP**steps, QPointF(event.position()))
            event.accept()
            return
        super().wheelEvent(event)

    def keyPressEvent(self, event) -> None:
        key = event.key()
        if key in (Qt.Key_Plus, Qt.Key_Equal):
            self.zoom_by(ZOOM_STEP)
        elif key in (Qt.Key_Minus, Qt.Key_Underscore):
            self.zoom_by(1.0 / ZOOM_STEP)
        elif key == Qt.Key_F and not event.modifiers() & (Qt.ControlModifier | Qt.AltModifier):
            self.fit_to_window()
        elif key == Qt.Key_1 and not event.modifiers() & (Qt.ControlModifier | Qt.AltModifier):
            self.set_zoom(1.0, self.widget_to_image(self._last_mouse) if self._last_mouse else None)
        elif key == Qt.Key_Space:
            if not event.isAutoRepeat():
                self._space_down = True
                self.viewport().setCursor(Qt.OpenHandCursor)
        else:
            event.ignore()
            return
        event.accept()

    def keyReleaseEvent(self, event) -> None:
        if event.key() == Qt.Key_Space and not event.isAutoRepeat():
            self._space_down = False
            if self._pan_last is None:
                self.viewport().setCursor(Qt.CrossCursor if self._box_mode else Qt.ArrowCursor)
            event.accept()
            return
        event.ignore()

    def focusOutEvent(self, event) -> None:
        self._space_down = False
        super().focusOutEvent(event)

    def _update_box(self, x: float, y: float) -> None:
        x0, y0 = self._box_start
        rect = QRectF(QPointF(x0, y0), QPointF(x, y)).normalized()
        if self._box_item is None:
            self._box_item = QGraphicsRectItem()
            self._box_item.setPen(_pen("yellow", 1.0, True))
            self._box_item.setZValue(100)
            self._scene.addItem(self._box_item)
        self._box_item.setRect(rect)

    def _remove_box(self) -> None:
        if self._box_item is not None:
            self._scene.removeItem(self._box_item)
            self._box_item = None
