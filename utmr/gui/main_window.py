"""The workbench's main window: the page list, menus, status bar and what is remembered.

The layout comes from ``qt_ui/main_window.ui`` (Qt Designer, loaded at run time). The pages are
listed in :data:`PAGES`, one line each: a key, the title in the page list and
``"module:Class"`` of the page (``None`` for a page not built yet, which shows a plain
placeholder). A page class is built as ``Class(session, settings, parent)`` and may define
``image_views()`` (for the zoom menu), ``activated()`` (brought to the front), ``can_close()``
(before the window closes) and ``shutdown()`` (stop its workers).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from PyQt5 import uic
from PyQt5.QtCore import Qt, QTimer
from PyQt5.QtGui import QKeySequence
from PyQt5.QtWidgets import (
    QAction,
    QActionGroup,
    QLabel,
    QListWidgetItem,
    QMainWindow,
    QMessageBox,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from utmr import __version__
from utmr.gui import dialogs
from utmr.gui.session import CursorInfo, Session
from utmr.gui.settings import Settings
from utmr.gui.workers import Task
from utmr.resources import ui_path
from utmr.scan import Scan, read_scan


@dataclass(frozen=True)
class PageEntry:
    """One page of the window: ``key``, ``title`` and ``target`` ``"module:Class"`` (or None)."""

    key: str
    title: str
    target: str | None


PAGES: list[PageEntry] = [
    PageEntry("converter", "Converter", "utmr.gui.converter_page:ConverterPage"),
    PageEntry("player", "Player && processing", "utmr.gui.player_page:PlayerPage"),
    PageEntry("labeller", "Labeller", "utmr.gui.labeller_page:LabellerPage"),
    PageEntry("compare", "Comparison", "utmr.gui.compare_page:ComparePage"),
]


class ElidedLabel(QLabel):
    """A one-line label that ends in "..." where it is too narrow, its whole text in the
    tooltip; it takes the width it is given, not its text's."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self._full = ""
        self.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Preferred)

    def full_text(self) -> str:
        return self._full

    def set_full_text(self, text: str) -> None:
        self._full = text
        self.setToolTip(text)
        self._elide()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._elide()

    def _elide(self) -> None:
        self.setText(self.fontMetrics().elidedText(self._full, Qt.ElideRight, max(self.contentsRect().width(), 0)))


class PlaceholderPage(QWidget):
    """Stands in for a page that is not built yet (or cannot be loaded), and says so."""

    def __init__(self, title: str, why: str | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        name = title.replace("&&", "&")
        layout = QVBoxLayout(self)
        text = f"{name}: {name.lower()} page not built yet." if why is None else f"{name}: page not available ({why})."
        label = QLabel(text)
        label.setAlignment(Qt.AlignCenter)
        label.setWordWrap(True)
        label.setObjectName("placeholderLabel")
        layout.addWidget(label)


def build_page(entry: PageEntry, session: Session, settings: Settings, parent: QWidget) -> QWidget:
    """The page of ``entry``: a :class:`PlaceholderPage` when its target is None, or naming the
    error when its module cannot be imported."""
    if entry.target is None:
        return PlaceholderPage(entry.title, None, parent)
    module_name, _, class_name = entry.target.partition(":")
    try:
        page_class = getattr(importlib.import_module(module_name), class_name)
    except ImportError as error:
        return PlaceholderPage(entry.title, f"{module_name}: {error}", parent)
    return page_class(session, settings, parent)


SHORTCUTS_HELP = """<h3>Keyboard shortcuts</h3>
<table cellspacing="4">
<tr><td colspan="2"><b>Window</b></td></tr>
<tr><td>Ctrl+1 ... Ctrl+4</td><td>converter, player, labeller, comparison page</td></tr>
<tr><td>Ctrl+O / Ctrl+Shift+O</td><td>open a scan folder / a scan file</td></tr>
<tr><td>Ctrl+Shift+H</td><td>open the built-in phantom</td></tr>
<tr><td>Ctrl+L / Ctrl+S / Ctrl+Shift+S</td><td>load / save / save as parameters</td></tr>
<tr><td>Ctrl+Q</td><td>quit</td></tr>
<tr><td>Ctrl+PgDown / Ctrl+PgUp</td><td>next / previous stage in the processed view</td></tr>
<tr><td>Ctrl+= / Ctrl+- / Ctrl+0 / Ctrl+Shift+0</td><td>zoom in / out / fit / 100 %</td></tr>
<tr><td colspan="2"><b>Player (click a view or the transport bar first)</b></td></tr>
<tr><td>Space</td><td>play / pause</td></tr>
<tr><td>Left / Right (Shift: 10 frames)</td><td>step back / forward</td></tr>
<tr><td>Home / End</td><td>first / last frame</td></tr>
<tr><td>[ / ]</td><td>slower / faster (0.25x ... 8x)</td></tr>
<tr><td>L</td><td>loop on / off</td></tr>
<tr><td>S</td><td>scanner mode (acquisition times) on / off</td></tr>
<tr><td>E</td><td>show every frame / skip frames to hold the rate</td></tr>
<tr><td>T</td><td>template mode: drag a box on a view to cut a template</td></tr>
<tr><td>A</td><td>automatic flood-fill seed (forget the clicked one)</td></tr>
<tr><td>Ctrl+R</td><td>run the chain over the whole scan and save detections</td></tr>
<tr><td>Ctrl+E</td><td>export the overlay as MP4</td></tr>
<tr><td colspan="2"><b>Image views</b></td></tr>
<tr><td>click</td><td>set the flood-fill seed (player)</td></tr>
<tr><td>Ctrl+wheel, + / -</td><td>zoom about the cursor</td></tr>
<tr><td>F / 1</td><td>fit / 100 %</td></tr>
<tr><td>middle drag, wheel, scroll bars</td><td>pan (in the labeller also Space+drag)</td></tr>
</table>"""


class MainWindow(QMainWindow):
    """The workbench window (see the module docstring)."""

    def __init__(self, settings: Settings | None = None, session: Session | None = None):
        super().__init__()
        uic.loadUi(str(ui_path("main_window")), self)
        self.settings = settings or Settings()
        self.session = session or Session(self)
        self.pages: dict[str, QWidget] = {}
        self._open_task: Task | None = None
        for entry in PAGES:
            page = build_page(entry, self.session, self.settings, self)
            self.pages[entry.key] = page
            self.pageStack.addWidget(page)
            item = QListWidgetItem(entry.title.replace("&&", "&"))
            item.setData(Qt.UserRole, entry.key)
            self.pageList.addItem(item)
        self.pageList.currentRowChanged.connect(self._page_row_changed)
        self._build_page_menu()
        self._build_stage_menu()
        self._build_status_bar()
        self._connect_actions()
        self.session.scan_changed.connect(self._scan_changed)
        self.session.frame_changed.connect(self._frame_changed)
        self.session.cursor_changed.connect(self._cursor_changed)
        self.session.preset_changed.connect(self._preset_changed)
        self.session.message.connect(self.show_message)
        self.session.page_requested.connect(self.show_page)
        self._rebuild_recent_menu()
        geometry = self.settings.geometry()
        if geometry is not None:
            self.restoreGeometry(geometry)
        self.show_page(self.settings.page() if self.settings.page() in self.pages else "player")
        self._preset_changed()

    # -- pages ---------------------------------------------------------------------------------

    def page(self, key: str) -> QWidget:
        return self.pages[key]

    def current_key(self) -> str:
        return PAGES[self.pageStack.currentIndex()].key

    def show_page(self, key: str) -> None:
        """Bring page ``key`` to the front."""
        index = [e.key for e in PAGES].index(key)
        self.pageList.setCurrentRow(index)
        self.pageStack.setCurrentIndex(index)

    def _page_row_changed(self, row: int) -> None:
        if row < 0:
            return
        self.pageStack.setCurrentIndex(row)
        self.settings.set_page(PAGES[row].key)
        page = self.pageStack.currentWidget()
        if hasattr(page, "activated"):
            page.activated()
        has_stages = hasattr(page, "set_stage")
        for action in (self.actionNextStage, self.actionPreviousStage):
            action.setEnabled(has_stages)
        self.menuStage.setEnabled(has_stages)

    def _build_page_menu(self) -> None:
        for i, entry in enumerate(PAGES):
            action = QAction(entry.title, self)
            action.setShortcut(QKeySequence(f"Ctrl+{i + 1}"))
            action.triggered.connect(lambda _=False, key=entry.key: self.show_page(key))
            self.menuPages.addAction(action)
            self.addAction(action)

    def _build_stage_menu(self) -> None:
        player = self.pages.get("player")
        self._stage_group = QActionGroup(self)
        self._stage_actions: dict[str, QAction] = {}
        if player is None or not hasattr(player, "stage_names"):
            self.menuStage.setEnabled(False)
            return
        for name, label in player.stage_names():
            action = QAction(label, self, checkable=True)
            action.triggered.connect(lambda _=False, n=name: self._choose_stage(n))
            self._stage_group.addAction(action)
            self.menuStage.addAction(action)
            self._stage_actions[name] = action
        player.stage_changed.connect(self._stage_changed)
        self._stage_changed(player.stage())

    def _choose_stage(self, name: str) -> None:
        self.show_page("player")
        self.pages["player"].set_stage(name)

    def _stage_changed(self, name: str) -> None:
        action = self._stage_actions.get(name)
        if action is not None:
            action.setChecked(True)

    # -- status bar ----------------------------------------------------------------------------

    def _build_status_bar(self) -> None:
        """Messages on the left, in a label that takes the room the facts on the right leave
        (ending in "..." with the whole text in its tooltip when too long), so a message never
        runs into them."""
        bar = self.statusBar()
        self.messageLabel = ElidedLabel()
        self.messageLabel.setObjectName("messageLabel")
        bar.addWidget(self.messageLabel, 1)
        self._message_timer = QTimer(self)
        self._message_timer.setSingleShot(True)
        self._message_timer.timeout.connect(lambda: self.messageLabel.set_full_text(""))
        self.scanStatus = QLabel("no scan")
        self.frameStatus = QLabel("")
        self.spacingStatus = QLabel("")
        self.cursorStatus = QLabel("")
        self.presetStatus = QLabel("")
        self.cursorStatus.setMinimumWidth(260)
        for label in (self.scanStatus, self.frameStatus, self.spacingStatus, self.cursorStatus, self.presetStatus):
            label.setTextInteractionFlags(Qt.TextSelectableByMouse)
            label.setContentsMargins(6, 0, 6, 0)
            bar.addPermanentWidget(label)
        self.cursorStatus.setVisible(False)

    def show_message(self, text: str, timeout_ms: int = 8000) -> None:
        """Show ``text`` in the status bar for ``timeout_ms`` (0: until the next message)."""
        self.messageLabel.set_full_text(text)
        if timeout_ms:
            self._message_timer.start(timeout_ms)
        else:
            self._message_timer.stop()

    def message(self) -> str:
        """The status bar's message (whole, however it is shown)."""
        return self.messageLabel.full_text()

    def _scan_changed(self, scan: Scan) -> None:
        self.scanStatus.setText(f"scan: {scan.name}")
        row, col = scan.pixel_spacing_mm
        self.spacingStatus.setText(f"spacing {row:.4g} x {col:.4g} mm")
        self.setWindowTitle(f"utmr workbench - {scan.name}")
        self._frame_changed(self.session.frame)

    def _frame_changed(self, index: int) -> None:
        scan = self.session.scan
        if scan is None:
            return
        time = scan.frame_times_s[index] if index < scan.n_frames else float("nan")
        when = f" at {time:.2f} s" if time == time else ""
        self.frameStatus.setText(f"frame {index + 1}/{scan.n_frames}{when}")

    def _cursor_changed(self, info: CursorInfo | None) -> None:
        """The value under the cursor; the label is hidden off the image, leaving its room to
        the status bar's messages."""
        if info is None:
            self.cursorStatus.setText("")
            self.cursorStatus.setVisible(False)
            return
        self.cursorStatus.setText(f"x {info.x:.1f}  y {info.y:.1f}  value {info.value:.5g}  (gray {info.gray})")
        self.cursorStatus.setVisible(True)

    def _preset_changed(self) -> None:
        self.presetStatus.setText(f"parameters: {self.session.preset_title()}")
        self.actionSaveParams.setEnabled(True)

    # -- menus ---------------------------------------------------------------------------------

    def _connect_actions(self) -> None:
        self.actionOpenFolder.triggered.connect(self.choose_scan_folder)
        self.actionOpenFile.triggered.connect(self.choose_scan_file)
        self.actionOpenPhantom.triggered.connect(lambda: self.open_phantom())  # not triggered's False
        self.actionOpenParams.triggered.connect(lambda: self._player_call("load_preset_dialog"))
        self.actionSaveParams.triggered.connect(lambda: self._player_call("save_preset"))
        self.actionSaveParamsAs.triggered.connect(lambda: self._player_call("save_preset_as"))
        self.actionQuit.triggered.connect(self.close)
        self.actionNextStage.triggered.connect(lambda: self._player_call("next_stage", 1))
        self.actionPreviousStage.triggered.connect(lambda: self._player_call("next_stage", -1))
        self.actionZoomIn.setShortcuts([QKeySequence("Ctrl+="), QKeySequence("Ctrl++")])
        self.actionZoomIn.triggered.connect(lambda: self._zoom("in"))
        self.actionZoomOut.triggered.connect(lambda: self._zoom("out"))
        self.actionZoomFit.triggered.connect(lambda: self._zoom("fit"))
        self.actionZoomActual.triggered.connect(lambda: self._zoom("actual"))
        self.actionShortcuts.triggered.connect(self.show_shortcuts)
        self.actionAbout.triggered.connect(self.show_about)

    def _player_call(self, method: str, *args) -> None:
        player = self.pages.get("player")
        if player is not None and hasattr(player, method):
            getattr(player, method)(*args)

    def _zoom(self, how: str) -> None:
        page = self.pageStack.currentWidget()
        views = page.image_views() if hasattr(page, "image_views") else []
        for view in views:
            if how == "in":
                view.zoom_by(1.25)
            elif how == "out":
                view.zoom_by(0.8)
            elif how == "fit":
                view.fit_to_window()
            else:
                view.set_zoom(1.0)

    def show_shortcuts(self) -> None:
        box = QMessageBox(QMessageBox.Information, "Keyboard shortcuts", SHORTCUTS_HELP, QMessageBox.Close, self)
        box.setTextFormat(Qt.RichText)
        box.open()

    def show_about(self) -> None:
        QMessageBox.about(self, "About utmr",
                          f"<b>utmr {__version__}</b><p>Workbench for MR-guided guidewire tracking: marker "
                          "voids, vessel mask, wire spline, wall distance, tip angle and risk.</p>")

    # -- opening scans -------------------------------------------------------------------------

    def choose_scan_folder(self) -> None:
        path = dialogs.open_folder(self, "Open a scan folder (DICOM or PNG frames)", self.settings.folder("scan"))
        if path:
            self.open_scan(path)

    def choose_scan_file(self) -> None:
        path = dialogs.open_file(self, "Open a scan file (multi-frame DICOM)", self.settings.folder("scan"),
                                 "DICOM files (*.dcm *.dicom *.ima *);;All files (*)")
        if path:
            self.open_scan(path)

    def open_scan(self, path: str | Path, keep_preset: bool = False) -> Task | None:
        """Read the scan at ``path`` in a worker, then show it on the player page with
        parameters that fit it (the player's ``preset_for_scan``), or with the current ones
        whatever they are if ``keep_preset`` (a preset the user named)."""
        source = Path(path).expanduser()
        return self._read_in_worker(
            lambda progress, cancelled: read_scan(source, progress=progress, skip_bad_frames=True),
            str(source), lambda scan: self._scan_read(scan, source, keep_preset))

    def open_phantom(self, with_preset: bool = True) -> Task | None:
        """Open the built-in phantom (made in a worker) with its own truth (the live score
        scores against it at once), and with its preset unless ``with_preset`` is false."""
        from utmr.gui.app import PHANTOM_TRUTH_LABEL, phantom_preset, phantom_scan_and_truth

        def done(made) -> None:
            scan, truth = made
            self.session.set_scan(scan, truth, PHANTOM_TRUTH_LABEL)
            kept = ""
            if with_preset:  # asked now, not before: edits made while the phantom was made count too
                player = self.pages.get("player")
                if player is None or player._settle_unsaved("using the phantom's preset"):
                    self._player_call("apply_preset", *phantom_preset())
                else:
                    kept = f"; kept the unsaved parameters {self.session.preset_title()}"
            self.show_message(f"Opened the built-in phantom: {scan.n_frames} frames{kept}")
            self.show_page("player")

        return self._read_in_worker(lambda progress, cancelled: phantom_scan_and_truth(), "the built-in phantom",
                                    done)

    def _read_in_worker(self, job, what: str, done) -> Task | None:
        if self._open_task is not None:
            self.session.say("Still reading the previous scan.")
            return None
        self.show_message(f"Reading {what} ...", 0)
        task = Task(job, "reading", self)
        task.progress.connect(lambda n, total: self.show_message(f"Reading {what}: {n}/{total}", 0))
        task.succeeded.connect(done)
        task.failed.connect(lambda message: (self.show_message(""),
                                             dialogs.error(self, "Cannot open the scan", message)))
        task.finished.connect(self._open_finished)
        self._open_task = task
        task.start()
        return task

    def _scan_read(self, scan: Scan, source: Path, keep_preset: bool) -> None:
        player = self.pages.get("player")
        chosen = ""
        if not keep_preset and hasattr(player, "preset_for_scan"):
            chosen = "; " + player.preset_for_scan(scan)
        self.session.set_scan(scan)
        self.settings.set_folder("scan", source)
        self.settings.add_recent_scan(source)
        self._rebuild_recent_menu()
        lost = f"; {len(scan.lost)} frame(s) could not be read" if scan.lost else ""
        self.show_message(f"Opened {scan.name}: {scan.n_frames} frames{lost}{chosen}")
        self.show_page("player")

    def _open_finished(self) -> None:
        task, self._open_task = self._open_task, None
        if task is not None:
            task.wait()
            task.deleteLater()

    def reading(self) -> bool:
        """True while a scan is being read."""
        return self._open_task is not None

    def _rebuild_recent_menu(self) -> None:
        self.menuRecent.clear()
        recent = self.settings.recent_scans()
        for i, path in enumerate(recent):
            action = self.menuRecent.addAction(f"&{i + 1} {path}")
            action.triggered.connect(lambda _=False, p=path: self.open_scan(p))
        if recent:
            self.menuRecent.addSeparator()
            clear = self.menuRecent.addAction("Clear the list")
            clear.triggered.connect(lambda: (self.settings.clear_recent_scans(), self._rebuild_recent_menu()))
        self.menuRecent.setEnabled(bool(recent))

    # -- closing -------------------------------------------------------------------------------

    def closeEvent(self, event) -> None:
        for page in self.pages.values():
            if hasattr(page, "can_close") and not page.can_close():
                event.ignore()
                return
        for page in self.pages.values():
            if hasattr(page, "shutdown"):
                page.shutdown()
        if self._open_task is not None:
            self._open_task.wait()
        self.settings.set_geometry(self.saveGeometry())
        self.settings.sync()
        event.accept()
