"""The labeller's Qt widget: a :class:`~utmr.labeler.model.LabelModel` on an
:class:`~utmr.gui.image_view.ImageView`, with the frame list, the point table and the keys.

The layout is ``qt_ui/labeler.ui``. The widget only draws and forwards: every edit goes through
the model, which records undo steps and autosaves (to the scan's recovery file until a labels
file is chosen; opening the scan again offers to restore it). Nothing above or beside the image
changes size with its text, so the image never moves under the cursor. It can stand alone
(``utmr label``) or be a page of the workbench: it offers ``image_views()``, ``can_close()`` and
``shutdown()``, takes a scan with :meth:`LabelerWidget.set_scan` and the chain's parameters for
pre-labelling with :meth:`LabelerWidget.set_params`.

Mouse: left click adds a point (on the image, at the sub-pixel position under the cursor);
left press on a point selects it and dragging moves it (keeping the grab offset); Shift+click
adds even next to an existing point; right click deletes the point under the cursor. The keys
are in :data:`KEYS`.
"""

from __future__ import annotations

import html
import time
from pathlib import Path
from typing import Callable

import numpy as np
from PyQt5 import uic
from PyQt5.QtCore import Qt, QTimer, pyqtSignal
from PyQt5.QtGui import QBrush, QColor, QKeySequence
from PyQt5.QtWidgets import (
    QHeaderView,
    QListWidgetItem,
    QMessageBox,
    QShortcut,
    QStyle,
    QTableWidgetItem,
    QWidget,
)

from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.labeler import recovery
from utmr.labeler.model import (
    EDITED,
    HAND,
    PREDICTED,
    STATE_EMPTY,
    STATE_LABELLED,
    STATE_UNCONFIRMED,
    STATE_UNLABELLED,
    LabelModel,
)
from utmr.labeler.slicer_export import export_markups
from utmr.resources import preset_path, ui_path
from utmr.scan import Scan, Window

HIT_RADIUS_SCREEN_PX = 8.0
HIT_RADIUS_MAX_PX = 8.0
NUDGE_PX = 0.1

# (key sequence, what it does) in the order the help shows them.
KEYS: list[tuple[str, str]] = [
    ("Left / Right", "previous / next frame"),
    ("Shift+Left / Shift+Right", "10 frames back / forward"),
    ("Home / End", "first / last frame"),
    ("N", "next frame not yet checked"),
    ("G", "jump to frame (type the number, Enter)"),
    ("click", "add a point (Shift+click: even next to another point)"),
    ("drag a point", "move it; right click: delete it"),
    ("Delete / Backspace", "delete the selected point"),
    ("Tab / Shift+Tab", "select next / previous point"),
    ("Alt+arrows", f"nudge the selected point {NUDGE_PX} px (Alt+Shift: 1 px)"),
    ("C", "copy the points of the previous frame"),
    ("E", "checked: nothing here (removes the frame's points)"),
    ("P", "pre-label: the chain's markers as unconfirmed points"),
    ("Enter", "confirm the frame as shown (predictions included)"),
    ("Ctrl+Z / Ctrl+Shift+Z", "undo / redo (Ctrl+Y also redoes)"),
    ("H", "hide / show the points"),
    ("Ctrl+wheel, + / -", "zoom about the cursor"),
    ("F / 1", "fit to window / 100 %"),
    ("middle drag, Space+drag", "pan (wheel and scroll bars scroll)"),
]

STATE_STYLE = {
    STATE_UNLABELLED: ("#8a5a00", QColor(58, 44, 22), "·"),
    STATE_UNCONFIRMED: ("#b34700", QColor(64, 34, 14), "?"),
    STATE_EMPTY: ("#2a6f8f", QColor(20, 40, 52), "∅"),
    STATE_LABELLED: ("#2e7d32", QColor(22, 46, 24), "●"),
}

ORIGIN_COLORS = {HAND: (70, 235, 70), EDITED: (0, 210, 255), PREDICTED: (120, 170, 255)}
UNCONFIRMED_COLOR = (255, 150, 0)
SELECTED_COLOR = (255, 255, 0)

Predictor = Callable[[int], np.ndarray]


def chain_predictor(scan: Scan, params) -> Predictor:
    """``predict(i)``: the processing chain's detections ``(m, 2)`` [x, y] px on frame ``i`` of
    ``scan`` (the series window, as ``utmr detect`` sees it: with the previous frame's track as
    the prior, the frames before it run first when needed, see
    :class:`~utmr.pipeline.history.TrackHistory`). Not thread-safe: one caller at a time.
    Raises ImportError without the pipeline."""
    from utmr.pipeline.chain import Chain
    from utmr.pipeline.history import TrackHistory

    history = TrackHistory(Chain(params))

    def predict(index: int) -> np.ndarray:
        result = history.run(scan.display, index, spacing_mm=scan.pixel_spacing_mm)
        return np.asarray(result.detected_xy, dtype=np.float64).reshape(-1, 2)

    return predict


def default_params():
    """The shipped phantom preset if present, else the schema defaults; with its name."""
    from utmr.pipeline.params import Params, load_preset

    path = preset_path("phantom")
    if path.is_file():
        return load_preset(path), "phantom"
    return Params.defaults(), "defaults"


def ask_restore(parent: QWidget | None, scan: Scan, model: LabelModel) -> bool:
    """Ask whether to restore the unsaved labels of ``scan`` in ``model`` (from its recovery
    file): True for Restore, False for Discard. Closing the box keeps them (True)."""
    path = model.recovery_path
    changed = time.strftime("%Y-%m-%d %H:%M", time.localtime(path.stat().st_mtime))
    n_points = sum(len(f.points) for f in model.points.frames)
    box = QMessageBox(QMessageBox.Question, "Restore unsaved labels?",
                      f"Labels of {scan.name} were never saved to a labels file, but they were "
                      f"autosaved to\n{path}\n(last change {changed}: {model.n_checked()} of "
                      f"{model.n_frames} frames checked, {n_points} points).\n\n"
                      "Restore them? Discard deletes the recovery file.", parent=parent)
    restore = box.addButton("Restore", QMessageBox.AcceptRole)
    discard = box.addButton("Discard", QMessageBox.DestructiveRole)
    box.setDefaultButton(restore)
    box.exec_()
    return box.clickedButton() is not discard


def keys_html() -> str:
    rows = "".join(f"<tr><td><b>{k}</b></td><td>{v}</td></tr>" for k, v in KEYS)
    return f"<small><table cellspacing='1'>{rows}</table></small>"


class LabelerWidget(QWidget):
    """The labeller (see the module docstring).

    Signals: ``frame_changed(int)``, ``cursor_moved(x, y)`` (image px) and ``cursor_left()``
    for a status bar, ``message(str)`` for short notices, ``title_changed(str)``.
    """

    frame_changed = pyqtSignal(int)
    cursor_moved = pyqtSignal(float, float)
    cursor_left = pyqtSignal()
    message = pyqtSignal(str)
    title_changed = pyqtSignal(str)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        uic.loadUi(str(ui_path("labeler")), self)
        self.scan: Scan | None = None
        self.model: LabelModel | None = None
        self.window_level: Window | None = None
        self.predictor: Predictor | None = None
        self.predictor_name = ""
        self.prelabel_task = None
        self._drag: tuple[int, np.ndarray, tuple[float, float]] | None = None
        self._press_on_point = False
        self._updating = False
        self.splitter.setStretchFactor(0, 0)
        self.splitter.setStretchFactor(1, 1)
        self.splitter.setStretchFactor(2, 0)
        self._sized = False
        self.pointsTable.verticalHeader().setDefaultSectionSize(20)
        header = self.pointsTable.horizontalHeader()
        header.setSectionResizeMode(0, QHeaderView.ResizeToContents)
        header.setSectionResizeMode(1, QHeaderView.ResizeToContents)
        header.setSectionResizeMode(2, QHeaderView.Stretch)
        self.keysLabel.setText(keys_html())
        self.stateBanner.set_banner_text("no scan")
        self._connect()
        self._make_shortcuts()
        self._set_enabled(False)

    # -----------------------------------------------------------------------------------------
    # Set-up

    def _connect(self) -> None:
        v = self.view
        v.pressed.connect(self._on_pressed)
        v.dragged.connect(self._on_dragged)
        v.released.connect(self._on_released)
        v.clicked.connect(self._on_clicked)
        v.cursor_moved.connect(self._on_cursor)
        v.cursor_left.connect(self._on_cursor_left)
        self.prevButton.clicked.connect(lambda: self._step(-1))
        self.nextButton.clicked.connect(lambda: self._step(1))
        self.nextUnlabelledButton.clicked.connect(self.go_next_unlabelled)
        self.frameSpin.valueChanged.connect(self._on_frame_spin)
        self.frameList.currentRowChanged.connect(self._on_frame_row)
        self.copyButton.clicked.connect(self.copy_previous)
        self.emptyButton.clicked.connect(lambda: self._edit(lambda m: m.mark_empty()))
        self.prelabelButton.clicked.connect(self.pre_label)
        self.confirmButton.clicked.connect(lambda: self._edit(lambda m: m.confirm_frame()))
        self.undoButton.clicked.connect(self.undo)
        self.redoButton.clicked.connect(self.redo)
        self.centerSpin.valueChanged.connect(self._on_window_spin)
        self.widthSpin.valueChanged.connect(self._on_window_spin)
        self.windowResetButton.clicked.connect(self.reset_window)
        self.pointsTable.itemChanged.connect(self._on_table_edit)
        self.pointsTable.itemSelectionChanged.connect(self._on_table_selection)
        self.showPointsCheck.toggled.connect(lambda _: self._draw_points())
        self.autosaveCheck.toggled.connect(self._on_autosave)
        self.openButton.clicked.connect(self.open_dialog)
        self.saveButton.clicked.connect(self.save)
        self.saveAsButton.clicked.connect(self.save_as_dialog)
        self.exportButton.clicked.connect(self.export_dialog)
        self.presetButton.clicked.connect(self.preset_dialog)

    def _make_shortcuts(self) -> None:
        bindings: list[tuple[str, Callable[[], None]]] = [
            ("Left", lambda: self._step(-1)),
            ("Right", lambda: self._step(1)),
            ("Shift+Left", lambda: self._step(-10)),
            ("Shift+Right", lambda: self._step(10)),
            ("Home", lambda: self.go_to(0)),
            ("End", lambda: self.go_to(self.model.n_frames - 1) if self.model else None),
            ("N", self.go_next_unlabelled),
            ("G", self._focus_frame_spin),
            ("Delete", self.delete_selected),
            ("Backspace", self.delete_selected),
            ("Tab", lambda: self._select_step(1)),
            ("Shift+Tab", lambda: self._select_step(-1)),
            ("Backtab", lambda: self._select_step(-1)),
            ("C", self.copy_previous),
            ("E", lambda: self._edit(lambda m: m.mark_empty())),
            ("P", self.pre_label),
            ("Ctrl+Z", self.undo),
            ("Ctrl+Shift+Z", self.redo),
            ("Ctrl+Y", self.redo),
            ("H", lambda: self.showPointsCheck.toggle()),
        ]
        for dx, dy, name in ((-1, 0, "Left"), (1, 0, "Right"), (0, -1, "Up"), (0, 1, "Down")):
            bindings.append((f"Alt+{name}", lambda dx=dx, dy=dy: self.nudge(dx * NUDGE_PX, dy * NUDGE_PX)))
            bindings.append((f"Alt+Shift+{name}", lambda dx=dx, dy=dy: self.nudge(float(dx), float(dy))))
        self.shortcuts: list[QShortcut] = []
        for sequence, slot in bindings:
            shortcut = QShortcut(QKeySequence(sequence), self)
            shortcut.setContext(Qt.WidgetWithChildrenShortcut)
            shortcut.activated.connect(slot)
            self.shortcuts.append(shortcut)

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if not self._sized:  # the image gets the width; the lists keep their comfortable size
            self._sized = True
            total = max(self.splitter.width(), 900)
            left = self._frame_list_width()
            self.splitter.setSizes([left, total - left - 300, 300])

    def _frame_list_width(self) -> int:
        """Width (px) at which the frame list shows its longest line in full ("2 pts, 2
        unconfirmed" after the longest source name), between 270 and 380 px."""
        sources = self.scan.sources if self.scan is not None else []
        longest = max(sources, key=len, default="IM_0000")
        n = self.model.n_frames if self.model is not None else 1000
        sample = f"{STATE_STYLE[STATE_UNCONFIRMED][2]} {n - 1:3d}  {longest}  9 pts, 9 unconfirmed"
        extent = self.frameList.style().pixelMetric(QStyle.PM_ScrollBarExtent, None, self.frameList)
        width = self.frameList.fontMetrics().horizontalAdvance(sample) + extent + 2 * self.frameList.frameWidth() + 8
        return int(min(380, max(270, width)))

    def keyPressEvent(self, event) -> None:
        """Enter confirms the frame, but only from the image or the frame list: in the frame
        box or a table cell it finishes typing (and arrives here ignored)."""
        if event.key() in (Qt.Key_Return, Qt.Key_Enter) and self.focusWidget() in (self.view, self.frameList, None):
            self._edit(lambda m: m.confirm_frame())
            event.accept()
            return
        super().keyPressEvent(event)

    def _set_enabled(self, on: bool) -> None:
        for w in (
            self.prevButton, self.nextButton, self.frameSpin, self.nextUnlabelledButton, self.copyButton,
            self.emptyButton, self.prelabelButton, self.confirmButton, self.centerSpin, self.widthSpin,
            self.windowResetButton, self.openButton, self.saveButton, self.saveAsButton, self.exportButton,
            self.presetButton, self.autosaveCheck,
        ):
            w.setEnabled(on)
        if not on:
            self.undoButton.setEnabled(False)
            self.redoButton.setEnabled(False)

    # -----------------------------------------------------------------------------------------
    # Scan, model, predictor

    def set_scan(self, scan: Scan, points_path: str | Path | None = None) -> None:
        """Label ``scan``: continue the truth file at ``points_path`` (checked against the scan)
        or start a new one there. Raises UtmrError on a bad file. Without ``points_path`` the
        labels go to the scan's recovery file until Save As; if it holds labels from an earlier
        session, the user chooses to restore or discard them."""
        autosave = self.autosaveCheck.isChecked()
        if points_path is None:
            model = self._model_without_file(scan, autosave)
        else:
            model = LabelModel.for_scan(scan, points_path, autosave=autosave)
        self.set_model(model, scan)

    def _model_without_file(self, scan: Scan, autosave: bool) -> LabelModel:
        """A model autosaving to the scan's recovery file: restored from it if the user wants."""
        path: Path | None = recovery.recovery_path(scan)
        if path.exists():
            try:
                restored = LabelModel.from_recovery(scan, path, autosave=autosave)
            except UtmrError as error:
                path = self._set_aside(path, error)
            else:
                if ask_restore(self, scan, restored):
                    return restored
                recovery.discard(path)
        return LabelModel.for_scan(scan, recovery_path=path, autosave=autosave)

    def _set_aside(self, path: Path, error: UtmrError) -> Path | None:
        """Tell the user the recovery file cannot be restored and move it out of the way; the
        path to autosave to now (None if it could not be moved: then nothing overwrites it)."""
        try:
            kept = recovery.set_aside(path)
        except (OSError, UtmrError) as move_error:
            dialogs.error(self, "Cannot restore the unsaved labels",
                          f"{error}\n\nIt could not be moved aside either ({move_error}), so the new labels "
                          "are not autosaved anywhere until you choose a file with Save as.")
            return None
        dialogs.error(self, "Cannot restore the unsaved labels",
                      f"{error}\n\nThe file is kept as {kept}; labelling starts afresh.")
        return path

    def set_model(self, model: LabelModel, scan: Scan) -> None:
        """Show ``model`` (a truth file matching ``scan``)."""
        if self.model is not None:
            self.model.remove_listener(self._on_model)
        self.scan = scan
        self.model = model
        model.predict = self.predictor
        model.add_listener(self._on_model)
        self._updating = True
        self.frameSpin.setRange(0, model.n_frames - 1)
        self.frameCountLabel.setText(f"/ {model.n_frames - 1}")
        self.autosaveCheck.setChecked(model.autosave)
        self.frameList.clear()
        for i in range(model.n_frames):
            self.frameList.addItem(QListWidgetItem())
            self._update_frame_item(i)
        self._updating = False
        self._set_window_spins(scan.window)
        self._set_enabled(True)
        self.view.set_image(self._display(model.frame), keep_view=False)
        self._refresh_frame()
        self._update_file_label()
        self.view.setFocus()

    def set_params(self, params, name: str = "parameters") -> None:
        """Pre-label with the processing chain under ``params`` (a pipeline ``Params``)."""
        if self.scan is None:
            raise UtmrError("open a scan before choosing pre-label parameters")
        self.set_predictor(chain_predictor(self.scan, params), name)

    def set_predictor(self, predict: Predictor | None, name: str = "") -> None:
        """Pre-label with ``predict(frame) -> (k, 2)`` (None: no pre-labelling)."""
        self.predictor = predict
        self.predictor_name = name
        if self.model is not None:
            self.model.predict = predict
        self.predictorLabel.setText(f"chain with preset: {name}" if predict else "no preset")

    def _ensure_predictor(self) -> bool:
        if self.predictor is not None:
            return True
        try:
            params, name = default_params()
            self.set_params(params, name)
        except ImportError as error:
            self._say(f"Pre-label unavailable: the processing chain cannot be loaded ({error})")
            return False
        except UtmrError as error:
            self._say(f"Pre-label unavailable: {error}")
            return False
        return True

    # -----------------------------------------------------------------------------------------
    # Page protocol

    def image_views(self) -> list:
        return [self.view]

    def can_close(self) -> bool:
        """True if closing loses nothing; asks to save when autosave does not cover the work."""
        if self.model is None or not self.model.needs_saving:
            return True
        answer = dialogs.save_discard_cancel(
            self, "Unsaved labels", "The labels have changes that are not saved. Save them?"
        )
        if answer == dialogs.CANCEL:
            return False
        if answer == dialogs.SAVE:
            return self.save()
        self.model.discard_recovery()
        return True

    def shutdown(self) -> None:
        if self.prelabel_task is not None:
            self.prelabel_task.cancel()
            self.prelabel_task.wait()

    def title(self) -> str:
        if self.model is None:
            return "utmr label"
        name = self.model.path.name if self.model.path else "unsaved labels"
        star = " *" if self.model.needs_saving else ""
        return f"utmr label: {name}{star} ({self.scan.name if self.scan else ''})"

    # -----------------------------------------------------------------------------------------
    # Model events

    def _on_model(self, event: str, frame: int) -> None:
        if event == "frame":
            self._refresh_frame()
            self.frame_changed.emit(frame)
        elif event == "points":
            self._update_frame_item(frame)
            if frame == self.model.frame:
                self._draw_points()
                self._fill_table()
                self._update_banner()
            self._update_progress()
            self._update_history()
            self._update_file_label()
        elif event == "selection":
            self._draw_points()
            self._select_table_row()
        elif event in ("saved", "recovery_saved", "save_error"):
            self._update_file_label()
            if event == "save_error":
                self._say(self.model.save_error)

    def _refresh_frame(self) -> None:
        m = self.model
        self.view.set_image(self._display(m.frame), keep_view=True)
        self._updating = True
        self.frameSpin.setValue(m.frame)
        self.frameList.setCurrentRow(m.frame)
        self._updating = False
        self._draw_points()
        self._fill_table()
        self._update_banner()
        self._update_progress()
        self._update_history()

    def _display(self, index: int) -> np.ndarray:
        return self.scan.display(index, self.window_level)

    # -----------------------------------------------------------------------------------------
    # Drawing

    def _draw_points(self) -> None:
        view = self.view
        view.clear_layer("points")
        if self.model is None or not self.showPointsCheck.isChecked():
            return
        pts = self.model.frame_points()
        if not len(pts):
            return
        origins, confirmed = self.model.origins(), self.model.confirmed()
        colors = [ORIGIN_COLORS[o] if c else UNCONFIRMED_COLOR for o, c in zip(origins, confirmed)]
        labels = [str(j + 1) if c else f"{j + 1}?" for j, c in enumerate(confirmed)]
        for want_confirmed in (True, False):
            idx = [j for j, c in enumerate(confirmed) if c == want_confirmed]
            if not idx:
                continue
            view.add_points(
                pts[idx], layer="points", color=[colors[j] for j in idx], shape="circle", size_px=15,
                width_px=1.5, dashed=not want_confirmed, labels=[labels[j] for j in idx],
            )
        view.add_points(pts, layer="points", color=colors, shape="plus", size_px=5, width_px=1.0, z=11)
        sel = self.model.selected
        if sel is not None:
            view.add_points(pts[[sel]], layer="points", color=SELECTED_COLOR, shape="square", size_px=22,
                            width_px=2.0, z=12)

    def _update_banner(self) -> None:
        m = self.model
        state = m.frame_state()
        n = len(m.frame_points())
        source = self.scan.sources[m.frame] if self.scan else ""
        text = {
            STATE_UNLABELLED: "NOT LOOKED AT YET: click the markers, E if there is nothing, Enter to accept as shown",
            STATE_UNCONFIRMED: f"{sum(not c for c in m.confirmed())} PREDICTED POINT(S) NOT CONFIRMED: "
            "drag or delete the wrong ones, then Enter",
            STATE_EMPTY: "checked: nothing here",
            STATE_LABELLED: f"checked: {n} point{'s' if n != 1 else ''}",
        }[state]
        color, background, _ = STATE_STYLE[state]
        self.stateBanner.set_banner_text(f"Frame {m.frame} ({source}): {text}")
        self.stateBanner.setStyleSheet(f"background-color: {color}; color: white;")
        self.view.setBackgroundBrush(QBrush(background))

    def _update_frame_item(self, i: int) -> None:
        item = self.frameList.item(i)
        if item is None:
            return
        m = self.model
        state = m.frame_state(i)
        n = len(m.points.frames[i].points)
        color, _, mark = STATE_STYLE[state]
        unconfirmed = n - sum(m.confirmed(i))
        detail = {
            STATE_UNLABELLED: "not looked at",
            STATE_UNCONFIRMED: f"{n} pts, {unconfirmed} unconfirmed",
            STATE_EMPTY: "empty",
            STATE_LABELLED: f"{n} point{'s' if n != 1 else ''}",
        }[state]
        source = self.scan.sources[i] if self.scan and i < len(self.scan.sources) else ""
        item.setText(f"{mark} {i:3d}  {source}  {detail}")
        item.setToolTip(f"frame {i} ({source}): {detail}")
        item.setForeground(QBrush(QColor(color)) if state != STATE_UNLABELLED else QBrush(QColor(120, 120, 120)))
        item.setData(Qt.UserRole, state)

    def _update_progress(self) -> None:
        m = self.model
        states = m.frame_states()
        self.progressLabel.setText(
            f"{m.n_checked()} / {m.n_frames} checked, {states.count(STATE_UNCONFIRMED)} unconfirmed, "
            f"{states.count(STATE_UNLABELLED)} not looked at"
        )

    def _update_history(self) -> None:
        m = self.model
        self.undoButton.setEnabled(m.can_undo())
        self.redoButton.setEnabled(m.can_redo())
        self.undoButton.setToolTip(f"Undo {m.undo_description()} (Ctrl+Z)" if m.can_undo() else "Nothing to undo")
        self.redoButton.setToolTip(f"Redo {m.redo_description()} (Ctrl+Shift+Z)" if m.can_redo() else "Nothing to redo")

    def _update_file_label(self) -> None:
        m = self.model
        where = m.path or m.recovery_path
        if m.save_error:
            text = f"<span style='color:#d32f2f'><b>{html.escape(m.save_error)}</b></span>"
        elif m.path is None and m.recovery_path is not None:
            text = (f"<b>no labels file yet</b>: every change is autosaved to the recovery file "
                    f"{html.escape(str(m.recovery_path))}<br>until Save as... chooses your file")
        elif m.path is None:
            text = "<b>not saved yet</b>: Save as... to choose the file (then every change is saved)"
        elif m.dirty:
            text = f"{html.escape(str(m.path))}<br><b>unsaved changes</b>"
        else:
            text = f"{html.escape(str(m.path))}<br>{'autosaved' if m.autosave else 'saved'}"
        self.fileLabel.setText(text)
        self.fileLabel.setToolTip(str(where) if where is not None else "")
        self.saveButton.setEnabled(m.path is not None and m.dirty)
        self.title_changed.emit(self.title())

    def _fill_table(self) -> None:
        m = self.model
        pts = m.frame_points()
        origins, confirmed = m.origins(), m.confirmed()
        self._updating = True
        table = self.pointsTable
        table.setRowCount(len(pts))
        for j, (x, y) in enumerate(pts):
            for col, value in enumerate((f"{x:.2f}", f"{y:.2f}")):
                item = QTableWidgetItem(value)
                item.setTextAlignment(Qt.AlignRight | Qt.AlignVCenter)
                table.setItem(j, col, item)
            origin_item = QTableWidgetItem(origins[j] if confirmed[j] else "unconfirmed")
            origin_item.setToolTip(f"{origins[j]}, {'confirmed' if confirmed[j] else 'not confirmed yet (Enter)'}")
            origin_item.setFlags(origin_item.flags() & ~Qt.ItemIsEditable)
            color = ORIGIN_COLORS[origins[j]] if confirmed[j] else UNCONFIRMED_COLOR
            origin_item.setForeground(QBrush(QColor(*color).darker(130)))
            table.setItem(j, 2, origin_item)
        self.pointsLabel.setText(f"Points of frame {m.frame} ({len(pts)})")
        self._updating = False
        self._select_table_row()

    def _select_table_row(self) -> None:
        self._updating = True
        sel = self.model.selected if self.model else None
        if sel is None:
            self.pointsTable.clearSelection()
        else:
            self.pointsTable.selectRow(sel)
        self._updating = False

    # -----------------------------------------------------------------------------------------
    # Mouse on the image

    def _hit(self, x: float, y: float) -> int | None:
        radius = min(self.view.screen_to_image_distance(HIT_RADIUS_SCREEN_PX), HIT_RADIUS_MAX_PX)
        return self.model.nearest_point(x, y, radius)

    def _on_pressed(self, x: float, y: float, button: int, modifiers: int) -> None:
        self._press_on_point = False
        if self.model is None or button != Qt.LeftButton or modifiers & Qt.ShiftModifier:
            return
        j = self._hit(x, y)
        if j is None:
            return
        self._press_on_point = True
        self.model.select(j)
        self.model.begin_group("move point")
        self._drag = (j, self.model.frame_points()[j].copy(), (x, y))

    def _on_dragged(self, x: float, y: float, buttons: int, modifiers: int) -> None:
        if self._drag is None or not buttons & Qt.LeftButton:
            return
        j, start, (px, py) = self._drag
        self.model.move_point(j, start[0] + x - px, start[1] + y - py)

    def _on_released(self, x: float, y: float, button: int, modifiers: int) -> None:
        if self._drag is not None and button == Qt.LeftButton:
            self._drag = None
            self.model.end_group()

    def _on_clicked(self, x: float, y: float, button: int, modifiers: int) -> None:
        if self.model is None:
            return
        if button == Qt.LeftButton:
            if self._press_on_point:
                return
            if self.model.inside(x, y):
                self.model.add_point(x, y)
        elif button == Qt.RightButton:
            j = self._hit(x, y)
            if j is not None:
                self.model.delete_point(j)

    def _on_cursor(self, x: float, y: float) -> None:
        self.cursor_moved.emit(x, y)
        if self.scan is None:
            return
        index = self.view.pixel_index(x, y)
        if index is None:
            self.cursorLabel.setText(f"x {x:.2f}  y {y:.2f}  (off the image)")
            return
        col, row = index
        value = float(self.scan.frames[self.model.frame, row, col])
        self.cursorLabel.setText(f"x {x:.2f}  y {y:.2f}  pixel ({col}, {row})  value {value:.1f}")

    def _on_cursor_left(self) -> None:
        self.cursorLabel.setText("")
        self.cursor_left.emit()

    # -----------------------------------------------------------------------------------------
    # Actions

    def _say(self, text: str) -> None:
        self.message.emit(text)
        self.cursorLabel.setText(text)

    def _edit(self, action: Callable[[LabelModel], object]) -> None:
        if self.model is None:
            return
        try:
            action(self.model)
        except UtmrError as error:
            self._say(str(error))

    def go_to(self, frame: int) -> None:
        if self.model is not None:
            self.model.go_to(max(0, min(int(frame), self.model.n_frames - 1)))

    def _step(self, step: int) -> None:
        if self.model is not None:
            self.go_to(self.model.frame + step)

    def go_next_unlabelled(self) -> None:
        if self.model is None:
            return
        frame = self.model.next_unlabelled()
        if frame is None:
            self._say("Every frame is checked.")
        else:
            self.go_to(frame)

    def _focus_frame_spin(self) -> None:
        self.frameSpin.setFocus()
        self.frameSpin.selectAll()

    def _on_frame_spin(self, value: int) -> None:
        if not self._updating:
            self.go_to(value)
            QTimer.singleShot(0, self.view.setFocus)  # after the Enter that committed the box

    def _on_frame_row(self, row: int) -> None:
        if not self._updating and row >= 0:
            self.go_to(row)

    def delete_selected(self) -> None:
        self._edit(lambda m: m.delete_selected())

    def _select_step(self, step: int) -> None:
        m = self.model
        if m is None:
            return
        k = len(m.frame_points())
        if k:
            m.select(0 if m.selected is None and step > 0 else ((m.selected if m.selected is not None else 0) + step) % k)

    def nudge(self, dx: float, dy: float) -> None:
        """Move the selected point by ``(dx, dy)`` image px."""
        m = self.model
        if m is None or m.selected is None:
            return
        x, y = m.frame_points()[m.selected]
        self._edit(lambda model: model.move_point(model.selected, x + dx, y + dy))

    def copy_previous(self) -> None:
        self._edit(lambda m: self._say(f"Copied {m.copy_from_previous()} point(s) from frame {m.frame - 1}."))

    def undo(self) -> None:
        if self.model is not None and not self.model.undo():
            self._say("Nothing to undo.")

    def redo(self) -> None:
        if self.model is not None and not self.model.redo():
            self._say("Nothing to redo.")

    def pre_label(self) -> None:
        """Run the predictor on the current frame in a worker; add its points as unconfirmed."""
        if self.model is None or self.prelabel_task is not None or not self._ensure_predictor():
            return
        from utmr.gui.workers import Task

        frame, predict = self.model.frame, self.predictor
        task = Task(lambda progress, cancelled: predict(frame), "pre-label", self)
        task.succeeded.connect(lambda xy: self._prelabel_done(frame, xy))
        task.failed.connect(lambda text: self._say(f"Pre-label of frame {frame} failed: {text}"))
        task.finished.connect(self._prelabel_finished)
        self.prelabel_task = task
        self.prelabelButton.setEnabled(False)
        self._say(f"Pre-labelling frame {frame} ...")
        task.start()

    def _prelabel_done(self, frame: int, xy) -> None:
        if self.model is None or self.model.frame != frame:
            self._say(f"Pre-label result for frame {frame} dropped: another frame is shown now.")
            return
        try:
            n = self.model.pre_label(lambda _: xy)
        except UtmrError as error:
            self._say(str(error))
            return
        self._say(f"Pre-label: {n} predicted point(s) on frame {frame}; Enter confirms them.")

    def _prelabel_finished(self) -> None:
        task, self.prelabel_task = self.prelabel_task, None
        if task is not None:
            task.wait()
        self.prelabelButton.setEnabled(self.model is not None)

    # -----------------------------------------------------------------------------------------
    # Table

    def _on_table_edit(self, item: QTableWidgetItem) -> None:
        if self._updating or self.model is None or item.column() > 1:
            return
        row = item.row()
        try:
            x = float(self.pointsTable.item(row, 0).text())
            y = float(self.pointsTable.item(row, 1).text())
        except ValueError:
            self._say(f"Point {row + 1}: {item.text()!r} is not a number")
            self._fill_table()
            return
        if not self.model.inside(x, y):
            self._say(f"Point {row + 1}: ({x}, {y}) is off the image")
            self._fill_table()
            return
        self._edit(lambda m: m.move_point(row, x, y))

    def _on_table_selection(self) -> None:
        if self._updating or self.model is None:
            return
        rows = {index.row() for index in self.pointsTable.selectionModel().selectedRows()}
        self.model.select(min(rows) if rows else None)

    # -----------------------------------------------------------------------------------------
    # Window level

    def _set_window_spins(self, window: Window) -> None:
        self._updating = True
        decimals = 0 if window.width >= 50 else 3
        self.centerSpin.setDecimals(decimals)
        self.widthSpin.setDecimals(decimals)
        self.centerSpin.setValue(window.center)
        self.widthSpin.setValue(window.width)
        step = max(10.0 ** -decimals, round(window.width / 50.0, decimals))
        self.centerSpin.setSingleStep(step)
        self.widthSpin.setSingleStep(step)
        self._updating = False
        self.window_level = Window(center=float(window.center), width=float(window.width))

    def set_window(self, window: Window) -> None:
        """Show the frames through ``window`` (the series window is kept for pre-labelling)."""
        self._set_window_spins(window)
        if self.model is not None:
            self.view.set_image(self._display(self.model.frame))

    def reset_window(self) -> None:
        if self.scan is not None:
            self.set_window(self.scan.window)

    def _on_window_spin(self, _value: float) -> None:
        if self._updating or self.scan is None:
            return
        self.set_window(Window(center=self.centerSpin.value(), width=self.widthSpin.value()))

    # -----------------------------------------------------------------------------------------
    # Files

    def _on_autosave(self, on: bool) -> None:
        if self.model is None:
            return
        self.model.autosave = on
        if on and self.model.dirty and self.model.path is not None:
            self.save()
        self._update_file_label()

    def save(self) -> bool:
        """Save to the current file (Save As when there is none); False if not saved."""
        if self.model is None:
            return False
        if self.model.path is None:
            return self.save_as_dialog()
        try:
            self.model.save()
        except UtmrError as error:
            dialogs.error(self, "Cannot save the labels", str(error))
            return False
        return True

    def save_as_dialog(self) -> bool:
        if self.model is None:
            return False
        start = str(self.model.path or Path.cwd() / f"{recovery.safe_name(self.scan.name)}.truth.json")
        path = dialogs.save_file(self, "Save labels as", start, "utmr points (*.json)")
        if not path:
            return False
        try:
            self.model.save_as(path, force=True)  # the file dialog has asked about replacing
        except UtmrError as error:
            dialogs.error(self, "Cannot save the labels", str(error))
            return False
        self._say(f"Labels saved to {path}; every change is saved there now.")
        return True

    def open_dialog(self) -> None:
        if self.scan is None or not self.can_close():
            return
        start = str(self.model.path.parent if self.model and self.model.path else Path.cwd())
        path = dialogs.open_file(self, "Open a truth points file", start, "utmr points (*.json);;All files (*)")
        if path:
            self.open_points(path)

    def open_points(self, path: str | Path) -> bool:
        """Continue the truth file at ``path`` for the open scan; False (and a message) if refused."""
        try:
            self.set_scan(self.scan, path)
        except UtmrError as error:
            dialogs.error(self, "Cannot open the labels", str(error))
            return False
        return True

    def export_dialog(self) -> None:
        if self.model is None:
            return
        base = self.model.path.with_suffix("") if self.model.path else Path.cwd() / recovery.safe_name(self.scan.name)
        path = dialogs.save_file(self, "Export 3D Slicer markups", f"{base}.mrk.json", "Slicer markups (*.mrk.json)")
        if not path:
            return
        try:
            written = export_markups(self.model.points, self.scan, path, force=True)
        except UtmrError as error:
            dialogs.error(self, "Cannot export Slicer markups", str(error))
            return
        self._say(f"Slicer markups written to {written}")

    def preset_dialog(self) -> None:
        if self.scan is None:
            return
        path = dialogs.open_file(self, "Preset for pre-labelling", str(preset_path("phantom").parent),
                                 "Presets (*.json);;All files (*)")
        if not path:
            return
        try:
            from utmr.pipeline.params import load_preset

            self.set_params(load_preset(path), Path(path).stem)
        except ImportError as error:
            dialogs.error(self, "Pre-label unavailable", f"the processing chain cannot be loaded: {error}")
        except UtmrError as error:
            dialogs.error(self, "Cannot use the preset", str(error))


def run_standalone(scan: Scan, points_path: str | Path | None, *, autosave: bool = True):
    """A main window with the labeller and the visualiser as tabs (for ``utmr label``); the
    visualiser shows the labeller's truth as it is now. Returns the window (not shown)."""
    from PyQt5.QtWidgets import QMainWindow, QTabWidget

    from utmr.labeler.visualiser import VisualiserWidget

    class LabelWindow(QMainWindow):
        def __init__(self):
            super().__init__()
            self.tabs = QTabWidget(self)
            self.labeler = LabelerWidget(self.tabs)
            self.visualiser = VisualiserWidget(self.tabs)
            self.tabs.addTab(self.labeler, "&Label")
            self.tabs.addTab(self.visualiser, "&Visualise")
            self.setCentralWidget(self.tabs)
            self.labeler.autosaveCheck.setChecked(autosave)
            self.labeler.title_changed.connect(self.setWindowTitle)
            status = self.statusBar()  # made now: made by the first message, it would shift the image
            self.labeler.message.connect(lambda text: status.showMessage(text, 8000))
            self.tabs.currentChanged.connect(self._tab_changed)
            menu = self.menuBar().addMenu("&File")
            for text, keys, slot in (
                ("&Open labels...", "Ctrl+O", self.labeler.open_dialog),
                ("&Save", "Ctrl+S", self.labeler.save),
                ("Save &as...", "Ctrl+Shift+S", self.labeler.save_as_dialog),
                ("&Export Slicer markups...", "Ctrl+E", self.labeler.export_dialog),
                ("Open &detections to compare...", "Ctrl+D", self._open_detections),
                ("&Quit", "Ctrl+Q", self.close),
            ):
                action = menu.addAction(text)
                action.setShortcut(QKeySequence(keys))
                action.triggered.connect(slot)
            self.labeler.set_scan(scan, points_path)
            self.visualiser.set_scan(scan)
            self.setWindowTitle(self.labeler.title())
            self.resize(1400, 900)

        def _tab_changed(self, index: int) -> None:
            if self.tabs.widget(index) is self.visualiser:
                self.visualiser.set_truth(self.labeler.model.points, self.labeler.model.path)
                self.visualiser.go_to(self.labeler.model.frame)
                self.visualiser.view.setFocus()
            else:
                self.visualiser.pause()
                self.labeler.view.setFocus()

        def _open_detections(self) -> None:
            self.tabs.setCurrentWidget(self.visualiser)
            self.visualiser.detections_dialog()

        def closeEvent(self, event):
            if self.labeler.can_close():
                self.labeler.shutdown()
                self.visualiser.shutdown()
                event.accept()
            else:
                event.ignore()

    return LabelWindow()
