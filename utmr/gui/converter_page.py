"""The converter page: choose a scan and an output folder, check the header, convert.

The page only wires widgets to :func:`utmr.scan.read_scan`, :func:`utmr.header.header_rows` and
:func:`utmr.convert.convert_scan`; reading and converting run in :class:`~utmr.gui.workers.Task`
threads with a progress bar and a cancel button. A non-empty output folder is replaced only after
the user says so; the conversion itself is atomic (nothing half-written on cancel or failure).
The output defaults to a folder named after the scan in the folder the last conversion went to,
else in ``~/utmr-converted`` (never beside the source: shared data is often read-only), and an
output whose folder cannot be written is refused with a message before anything starts.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from typing import Any
from pathlib import Path

from PyQt5 import uic
from PyQt5.QtWidgets import QTableWidgetItem, QWidget

from utmr.atomic import check_folder_target
from utmr.convert import convert_scan
from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.gui.session import Session
from utmr.gui.settings import Settings
from utmr.gui.workers import Task
from utmr.header import header_rows
from utmr.resources import ui_path
from utmr.scan import Scan, read_scan


OUTPUT_ROOT = "utmr-converted"
"""Folder in the user's home that holds conversions until another place is chosen."""


def output_name(scan: Scan) -> str:
    """A folder name for the conversion of ``scan``: the source folder's name (a file's stem),
    else the scan's name, with characters other than letters, digits, ``.``, ``_`` and ``-``
    replaced by ``_``."""
    path = scan.path
    name = (path.stem if path.is_file() else path.name) if path is not None else scan.name
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "scan"


def default_output_folder(scan: Scan, remembered_parent: str | Path | None = None) -> Path:
    """Where ``scan`` is converted unless the user says otherwise: :func:`output_name` in the
    folder the last conversion went to (``remembered_parent``), else in ``~/utmr-converted``.
    Never beside the source, which is often a read-only archive."""
    parent = Path(remembered_parent) if remembered_parent is not None else Path.home() / OUTPUT_ROOT
    return parent / output_name(scan)


def is_writable_folder(folder: Path) -> bool:
    """True if new files can be made in ``folder``: it is searchable and writable for this user,
    on a file system mounted read-write, and not marked read-only (no write bit at all, as a
    shared archive is; honoured even for the superuser, who could write anyway)."""
    try:
        mode = folder.stat().st_mode
        read_only_mount = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK) and not read_only_mount and bool(mode & 0o222)


def output_problem(out: Path) -> str | None:
    """Why the conversion cannot be written to ``out``, or None if it can. The folder is built
    beside ``out`` and renamed into place, so the nearest existing folder above ``out`` must be
    writable."""
    if out.exists() and not out.is_dir():
        return f"{out} exists and is not a folder; choose another output."
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a folder, so {out} cannot be made; choose another output."
    if not is_writable_folder(parent):
        return (f"Cannot write to {out}: the folder {parent} is read-only for you. "
                "Choose an output folder you can write to (Choose…).")
    return None


class ConverterPage(QWidget):
    """DICOM folder / output folder choosers, header table, frame rate, bit depth, convert."""

    def __init__(self, session: Session, settings: Settings, parent: QWidget | None = None):
        super().__init__(parent)
        uic.loadUi(str(ui_path("converter_page")), self)
        self.session = session
        self.settings = settings
        self.scan: Scan | None = None
        self.task: Task | None = None
        self._convert_after_read = False
        self._default_output = ""
        """The output folder this page filled in, or the one just converted to: replaced by the
        next scan's default (a folder the user typed for the next conversion is kept)."""
        self.browseFolderButton.clicked.connect(self.choose_source_folder)
        self.browseFileButton.clicked.connect(self.choose_source_file)
        self.browseOutputButton.clicked.connect(self.choose_output)
        self.sourceEdit.returnPressed.connect(self.read_source)
        self.convertButton.clicked.connect(self.convert)
        self.cancelButton.clicked.connect(self.cancel)
        self.playButton.clicked.connect(self.play_scan)
        self.headerTable.horizontalHeader().setStretchLastSection(True)
        self.headerTable.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 4)

    # -- choosing ------------------------------------------------------------------------------

    def choose_source_folder(self) -> None:
        path = dialogs.open_folder(self, "DICOM or PNG folder to convert", self.settings.folder("convert_source"))
        if path:
            self.set_source(path)

    def choose_source_file(self) -> None:
        path = dialogs.open_file(self, "Multi-frame DICOM file to convert", self.settings.folder("convert_source"),
                                 "DICOM files (*.dcm *.dicom *.ima *);;All files (*)")
        if path:
            self.set_source(path)

    def choose_output(self) -> None:
        path = dialogs.open_folder(self, "Output folder", self.settings.folder("convert_output"))
        if path:
            self.outputEdit.setText(path)
            self._remember_output(Path(path))

    def _remember_output(self, out: Path) -> None:
        """Remember the folder that holds ``out``: the next scan's default output goes there."""
        if out.parent.is_dir():
            self.settings.set_folder("convert_output", out.parent)

    def set_source(self, path: str | Path) -> None:
        """Show ``path`` as the source and read its header."""
        self.sourceEdit.setText(str(path))
        self.settings.set_folder("convert_source", path)
        self.read_source()

    # -- reading -------------------------------------------------------------------------------

    def read_source(self) -> None:
        """Read the scan named in the source field (in a worker) and show its header."""
        text = self.sourceEdit.text().strip()
        if not text or self.busy():
            return
        source = Path(text).expanduser()
        self.scan = None
        self.playButton.setEnabled(False)
        self.headerTable.setRowCount(0)
        self._start(Task(lambda progress, cancelled: read_scan(source, progress=progress, skip_bad_frames=True),
                         "reading", self), f"Reading {source} ...", self._read_done)

    def _read_done(self, scan: Scan) -> None:
        self.scan = scan
        rows = header_rows(scan)
        self.headerTable.setRowCount(len(rows))
        for i, (label, value) in enumerate(rows):
            self.headerTable.setItem(i, 0, QTableWidgetItem(label))
            self.headerTable.setItem(i, 1, QTableWidgetItem(value))
        self.headerTable.resizeColumnToContents(0)
        rate = scan.frame_rate_hz
        self.fpsSpin.setSpecialValueText(f"the scan's own ({rate:.3g} fps)" if rate else "the scan's own (2 fps)")
        self.bitsCombo.model().item(1).setEnabled(scan.raw is not None)
        if scan.raw is None and self.bitsCombo.currentIndex() == 1:
            self.bitsCombo.setCurrentIndex(0)
        shown = self.outputEdit.text().strip()
        if not shown or shown == self._default_output:
            remembered = self.settings.remembered_folder("convert_output")
            if remembered is not None and not is_writable_folder(remembered):
                remembered = None
            self._default_output = str(default_output_folder(scan, remembered))
            self.outputEdit.setText(self._default_output)
            self.outputEdit.setCursorPosition(0)
        self._status(f"Read {scan.n_frames} frames of {scan.image_size[0]} x {scan.image_size[1]} "
                                 f"from {scan.path or scan.name}.")
        self.playButton.setEnabled(True)
        self.log(f"read {scan.n_frames} frames from {scan.path or scan.name}; "
                 f"{len(scan.skipped)} file(s) skipped, {len(scan.lost)} frame(s) lost")
        for name, why in scan.skipped:
            self.log(f"skipped {name}: {why}")
        for name, why in scan.lost:
            self.log(f"LOST {name}: {why}")

    # -- converting ----------------------------------------------------------------------------

    def convert(self) -> None:
        """Convert the scan to the output folder, asking before a non-empty folder is replaced."""
        if self.busy():
            return
        source_text = self.sourceEdit.text().strip()
        if not source_text:
            self._status("Choose a DICOM folder or file first.")
            return
        if self.scan is None or self.scan.path is None or Path(source_text).expanduser().resolve() != Path(self.scan.path).resolve():
            self._convert_after_read = True
            self.read_source()
            return
        out_text = self.outputEdit.text().strip()
        if not out_text:
            self._status("Choose an output folder first.")
            return
        out = Path(out_text).expanduser()
        problem = output_problem(out)
        if problem is not None:
            self._status(problem, error=True)
            self.log(f"not converted: {problem}")
            return
        force = False
        if out.is_dir() and any(out.iterdir()):
            try:
                check_folder_target(out, force=True)
            except UtmrError as error:
                self._status(f"Not converted: {error}", error=True)
                self.log(f"not converted: {error}")
                return
            if not dialogs.confirm(self, "Replace the output folder?",
                                   f"{out} holds files utmr wrote earlier (and nothing else). Replace them with this conversion?"):
                self._status("Not converted: the output folder was kept as it was.")
                return
            force = True
        scan = self.scan
        bits = 16 if self.bitsCombo.currentIndex() == 1 else 8
        fps = self.fpsSpin.value() or None
        video = self.videoCheck.isChecked()

        def job(progress, cancelled):
            return convert_scan(scan, out, bits=bits, fps=fps, video=video, force=force,
                                progress=progress, cancelled=cancelled)

        self._start(Task(job, "conversion", self), f"Converting {scan.n_frames} frames to {out} ...",
                    self._convert_done)

    def _convert_done(self, report) -> None:
        text = (f"Wrote {report.n_frames} PNG frames" + (f", {report.video}" if report.video else "")
                + f" and manifest.json to {report.out_dir}.")
        self._status(text)
        self.log(text)
        for name, why in report.lost:
            self.log(f"LOST {name}: {why}")
        self._remember_output(Path(report.out_dir))
        self._default_output = self.outputEdit.text().strip()  # used: the next scan gets a new default

    def cancel(self) -> None:
        if self.task is not None:
            self.task.cancel()
            self._status("Cancelling ...")

    def play_scan(self) -> None:
        """Open the scan read here on the player page."""
        if self.scan is not None:
            self.session.set_scan(self.scan)
            self.session.show_page("player")

    # -- plumbing ------------------------------------------------------------------------------

    def busy(self) -> bool:
        """True while a read or a conversion runs."""
        return self.task is not None

    def _start(self, task: Task, text: str, on_success: Callable[[Any], None]) -> None:
        """Run ``task`` with ``on_success`` for its result; every signal is connected before it
        starts (a fast job could otherwise finish before its result has a receiver)."""
        self.task = task
        task.succeeded.connect(on_success)
        self._status(text)
        self.progressBar.setValue(0)
        self.convertButton.setEnabled(False)
        self.cancelButton.setEnabled(True)
        task.progress.connect(self._progress)
        task.failed.connect(self._failed)
        task.cancelled.connect(self._cancelled)
        task.finished.connect(self._finished)
        task.start()

    def _progress(self, done: int, total: int) -> None:
        self.progressBar.setMaximum(max(total, 1))
        self.progressBar.setValue(done)

    def _failed(self, message: str) -> None:
        self._convert_after_read = False
        self._status(message, error=True)
        self.log(f"ERROR {message}")

    def _cancelled(self) -> None:
        self._convert_after_read = False
        self._status("Cancelled; nothing was written.")
        self.log("cancelled; nothing was written")
        self.progressBar.setValue(0)

    def _finished(self) -> None:
        task, self.task = self.task, None
        if task is not None:
            task.wait()
            task.deleteLater()
        self.convertButton.setEnabled(True)
        self.cancelButton.setEnabled(False)
        if self._convert_after_read:
            self._convert_after_read = False
            if self.scan is not None:
                self.convert()

    def _status(self, text: str, *, error: bool = False) -> None:
        """The line under the Convert button; ``error`` shows it in red."""
        self.statusLabel.setText(text)
        self.statusLabel.setStyleSheet("color: #c0392b;" if error else "")

    def log(self, text: str) -> None:
        self.logView.appendPlainText(text)

    # -- page protocol -------------------------------------------------------------------------

    def can_close(self) -> bool:
        """Before the window closes: offer to stop a running conversion."""
        if not self.busy():
            return True
        if not dialogs.confirm(self, "Conversion running", "A conversion is running. Cancel it and quit?"):
            return False
        self.shutdown()
        return True

    def shutdown(self) -> None:
        if self.task is not None:
            self.task.cancel()
            self.task.wait()
