"""The converter page: choose a scan and an output folder, check the header, convert.

The page only wires widgets to :func:`utmr.scan.read_scan`, :func:`utmr.header.header_rows` and
:func:`utmr.convert.convert_scan`; reading and converting run in :class:`~utmr.gui.workers.Task`
threads with a progress bar and a cancel button. A non-empty output folder is replaced only after
the user says so; the conversion itself is atomic (nothing half-written on cancel or failure).
"""

from __future__ import annotations

from pathlib import Path

from PyQt5 import uic
from PyQt5.QtWidgets import QTableWidgetItem, QWidget

from utmr.convert import convert_scan
from utmr.gui import dialogs
from utmr.gui.session import Session
from utmr.gui.settings import Settings
from utmr.gui.workers import Task
from utmr.header import header_rows
from utmr.resources import ui_path
from utmr.scan import Scan, read_scan


def default_output_folder(source: Path) -> Path:
    """``<source>_converted`` beside the source folder or file."""
    return source.with_name(f"{source.stem if source.is_file() else source.name}_converted")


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
        self.browseFolderButton.clicked.connect(self.choose_source_folder)
        self.browseFileButton.clicked.connect(self.choose_source_file)
        self.browseOutputButton.clicked.connect(self.choose_output)
        self.sourceEdit.returnPressed.connect(self.read_source)
        self.convertButton.clicked.connect(self.convert)
        self.cancelButton.clicked.connect(self.cancel)
        self.playButton.clicked.connect(self.play_scan)
        self.headerTable.horizontalHeader().setStretchLastSection(True)
        self.headerTable.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)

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
            self.settings.set_folder("convert_output", path)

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
                         "reading", self), f"Reading {source} ...")
        self.task.succeeded.connect(self._read_done)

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
        if not self.outputEdit.text().strip() and scan.path is not None:
            self.outputEdit.setText(str(default_output_folder(scan.path)))
        self.statusLabel.setText(f"Read {scan.n_frames} frames of {scan.image_size[0]} x {scan.image_size[1]} "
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
            self.statusLabel.setText("Choose a DICOM folder or file first.")
            return
        if self.scan is None or self.scan.path is None or Path(source_text).expanduser().resolve() != Path(self.scan.path).resolve():
            self._convert_after_read = True
            self.read_source()
            return
        out_text = self.outputEdit.text().strip()
        if not out_text:
            self.statusLabel.setText("Choose an output folder first.")
            return
        out = Path(out_text).expanduser()
        if out.exists() and not out.is_dir():
            self.statusLabel.setText(f"{out} exists and is not a folder; choose another output.")
            return
        force = False
        if out.is_dir() and any(out.iterdir()):
            if not dialogs.confirm(self, "Replace the output folder?",
                                   f"{out} is not empty. Replace everything in it with the converted scan?"):
                self.statusLabel.setText("Not converted: the output folder was kept as it was.")
                return
            force = True
        scan = self.scan
        bits = 16 if self.bitsCombo.currentIndex() == 1 else 8
        fps = self.fpsSpin.value() or None
        video = self.videoCheck.isChecked()

        def job(progress, cancelled):
            return convert_scan(scan, out, bits=bits, fps=fps, video=video, force=force,
                                progress=progress, cancelled=cancelled)

        self._start(Task(job, "conversion", self), f"Converting {scan.n_frames} frames to {out} ...")
        self.task.succeeded.connect(self._convert_done)

    def _convert_done(self, report) -> None:
        text = (f"Wrote {report.n_frames} PNG frames" + (f", {report.video}" if report.video else "")
                + f" and manifest.json to {report.out_dir}.")
        self.statusLabel.setText(text)
        self.log(text)
        for name, why in report.lost:
            self.log(f"LOST {name}: {why}")
        self.settings.set_folder("convert_output", report.out_dir)

    def cancel(self) -> None:
        if self.task is not None:
            self.task.cancel()
            self.statusLabel.setText("Cancelling ...")

    def play_scan(self) -> None:
        """Open the scan read here on the player page."""
        if self.scan is not None:
            self.session.set_scan(self.scan)
            self.session.show_page("player")

    # -- plumbing ------------------------------------------------------------------------------

    def busy(self) -> bool:
        """True while a read or a conversion runs."""
        return self.task is not None

    def _start(self, task: Task, text: str) -> None:
        self.task = task
        self.statusLabel.setText(text)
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
        self.statusLabel.setText(message)
        self.log(f"ERROR {message}")

    def _cancelled(self) -> None:
        self._convert_after_read = False
        self.statusLabel.setText("Cancelled; nothing was written.")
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
