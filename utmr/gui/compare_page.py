"""The comparison page: truth against one or more runs of detections, as figures, plots and frames.

Load a truth file and detection files (or run the chain now over the open scan with the current
parameters), choose the cutoff (mm) and the matching method, and see:

- the summary table, one row per run: recall, precision, F1, the error's mean, SD, RMS, median
  and 95th percentile, the bias dx/dy (mm), Shapiro–Wilk and Welch's t-test against the first
  run (all from :func:`utmr.compare.score_run`, the one scoring module);
- the selected run's plots: per frame (pyqtgraph: true, correct and incorrect points and the mean
  error; click a frame to show it), the error histogram and the dx/dy scatter
  (:mod:`utmr.compare.plots` figures in matplotlib's Qt canvas; click a pair to show its frame),
  and the report's Markdown table;
- a frame viewer (:class:`~utmr.gui.image_view.ImageView`) marking each point correct (green),
  missed (orange ring) or incorrect (red cross), with a frame slider and jumps to the
  previous/next frame with a mistake.

"Write report…" writes :func:`utmr.compare.report.write_report`'s folder after asking before a
non-empty folder is replaced. A bad file is refused with a message naming the file and the field
(:class:`~utmr.points.PointsFileError`). The chain runs in a :class:`~utmr.gui.workers.Task` with
progress and cancel. Frame indices are 0-based, as in points files and reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg, NavigationToolbar2QT
from matplotlib.collections import PathCollection
from PyQt5 import uic
from PyQt5.QtCore import Qt, pyqtSignal
from PyQt5.QtWidgets import QFileDialog, QHeaderView, QTableWidgetItem, QWidget

from utmr.atomic import check_folder_target
from utmr.compare import DEFAULT_CUTOFF_MM, METHODS, RunScore, score_run
from utmr.compare import plots
from utmr.compare.report import run_t_tests, runs_table_markdown, write_report
from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.gui.live_score import (
    CORRECT_COLOUR,
    INCORRECT_COLOUR,
    POINTS_FILTER,
    POINTS_FOLDER,
    PointStatus,
    draw_point_status,
    legend_html,
    mm_text,
)
from utmr.gui.workers import Task
from utmr.pipeline import detect_scan
from utmr.points import PointsFile, PointsFileError, check_matches_scan, load_points
from utmr.resources import ui_path

TRUE_PEN = (34, 34, 34, 90)
ERROR_COLOUR = plots.ERROR_COLOUR
FRAME_CURSOR_COLOUR = "#8e44ad"
COLUMNS = (
    "run", "frames", "recall\n%", "precision\n%", "F1\n%", "mean\n(mm)", "SD\n(mm)", "RMS\n(mm)",
    "median\n(mm)", "p95\n(mm)", "bias dx\n(mm)", "bias dy\n(mm)", "Shapiro–Wilk\n(normality)",
    "Welch t-test\nvs first run",
)


def open_files(parent: QWidget | None, title: str, start: str, filters: str) -> list[str]:
    """Several files to read (tests replace this function)."""
    paths, _ = QFileDialog.getOpenFileNames(parent, title, start, filters)
    return list(paths)


@dataclass(frozen=True, eq=False)
class Run:
    """One run on the page: its ``label``, the ``detections`` (from ``path`` or the chain) and
    their ``score`` with the page's cutoff and method."""

    label: str
    detections: PointsFile
    path: Path | None
    score: RunScore


def _number_item(value: float, text: str) -> QTableWidgetItem:
    item = QTableWidgetItem(text)
    item.setData(Qt.UserRole, float(value))
    item.setTextAlignment(Qt.AlignRight | Qt.AlignVCenter)
    return item


def _percent_cell(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{100.0 * value:.1f}"


def _mm_cell(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{value:.2f}"


class ComparePage(QWidget):
    """The comparison page (see the module docstring).

    Built as ``ComparePage(session, settings, parent)`` by the main window; both may be None
    (tests). With a session the page follows its scan (taking the truth that comes with it, the
    built-in phantom's own, while no other truth was loaded) and runs the chain with its parameters;
    :meth:`set_scan` and :meth:`set_params_provider` do the same without one. ``detector(scan,
    params, *, progress, cancel) -> PointsFile`` runs the chain (default
    :func:`utmr.pipeline.detect_scan`).

    Signals: ``frame_changed(int)`` when the frame viewer shows another frame,
    ``runs_changed()`` when runs are added, removed or rescored.
    """

    title = "Comparison"
    frame_changed = pyqtSignal(int)
    runs_changed = pyqtSignal()

    def __init__(self, session=None, settings=None, parent: QWidget | None = None, *,
                 detector: Callable[..., PointsFile] = detect_scan):
        super().__init__(parent)
        uic.loadUi(str(ui_path("compare_page")), self)
        self.session = session
        self.settings = settings
        self._detector = detector
        self._scan = None
        self._params_provider: Callable[[], object] | None = None
        self._truth: PointsFile | None = None
        self._truth_path: Path | None = None
        self._truth_from_scan = False
        self._runs: list[Run] = []
        self._selected = -1
        self._frame = 0
        self._task: Task | None = None
        self._report_task: Task | None = None
        self._scatter_score: RunScore | None = None

        self.legendLabel.setText(legend_html())
        self._build_table()
        self._build_plots()
        self.mainSplitter.setStretchFactor(0, 2)
        self.mainSplitter.setStretchFactor(1, 1)
        self.leftSplitter.setStretchFactor(0, 0)
        self.leftSplitter.setStretchFactor(1, 1)
        self.mainSplitter.setSizes([950, 450])
        self.leftSplitter.setSizes([150, 600])
        self.progressBar.setVisible(False)
        self.truthButton.clicked.connect(self.choose_truth)
        self.addDetectionsButton.clicked.connect(self.choose_detections)
        self.runChainButton.clicked.connect(self.run_chain)
        self.cancelButton.clicked.connect(self.cancel)
        self.removeRunButton.clicked.connect(lambda: self.remove_run(self._selected))
        self.writeReportButton.clicked.connect(self.choose_report_folder)
        self.cutoffSpin.setValue(DEFAULT_CUTOFF_MM)
        self.cutoffSpin.valueChanged.connect(lambda _value: self.rescore())
        self.methodCombo.currentIndexChanged.connect(lambda _index: self.rescore())
        self.summaryTable.itemSelectionChanged.connect(self._table_selection_changed)
        self.frameSlider.valueChanged.connect(self.set_frame)
        self.frameSpin.valueChanged.connect(self.set_frame)
        self.previousBadButton.clicked.connect(lambda: self.jump_bad(-1))
        self.nextBadButton.clicked.connect(lambda: self.jump_bad(1))

        if session is not None:
            session.scan_changed.connect(self._session_scan_changed)
            self._params_provider = lambda: session.params
            if session.scan is not None:
                self._session_scan_changed(session.scan)
        self._update_controls()

    # -- building ------------------------------------------------------------------------------

    def _build_table(self) -> None:
        table = self.summaryTable
        table.setColumnCount(len(COLUMNS))
        table.setHorizontalHeaderLabels(list(COLUMNS))
        table.verticalHeader().setVisible(False)
        header = table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeToContents)  # every column as wide as its text:
        header.setStretchLastSection(False)  # a stretched last column is cut when the table scrolls

    def _build_plots(self) -> None:
        widget = self.perFramePlot
        widget.setBackground("w")
        self.countsPlot = widget.addPlot(row=0, col=0)
        self.errorPlot = widget.addPlot(row=1, col=0)
        widget.ci.layout.setRowStretchFactor(0, 3)
        widget.ci.layout.setRowStretchFactor(1, 2)
        self.errorPlot.setXLink(self.countsPlot)
        for plot, label in ((self.countsPlot, "points"), (self.errorPlot, "mean error (mm)")):
            plot.showGrid(x=True, y=True, alpha=0.25)
            plot.setLabel("left", label, color="k")
            plot.setMenuEnabled(False)
            plot.hideButtons()
            for axis in ("left", "bottom"):
                plot.getAxis(axis).setPen("k")
                plot.getAxis(axis).setTextPen("k")
                plot.getAxis(axis).enableAutoSIPrefix(False)
        self.errorPlot.setLabel("bottom", "frame (click to show it)", color="k")
        self.countsPlot.addLegend(offset=(-10, 2), labelTextColor="k", brush=(255, 255, 255, 210), colCount=3)
        green, red = pg.mkColor(CORRECT_COLOUR), pg.mkColor(INCORRECT_COLOUR)
        self.trueCurve = self.countsPlot.plot(pen=pg.mkPen(TRUE_PEN, width=6), name="true")
        self.correctCurve = self.countsPlot.plot(pen=pg.mkPen(green, width=1.5), symbol="o", symbolSize=5,
                                                 symbolBrush=green, symbolPen=green, name="correct")
        self.incorrectCurve = self.countsPlot.plot(pen=pg.mkPen(red, width=1.5), symbol="o", symbolSize=5,
                                                   symbolBrush=red, symbolPen=red, name="incorrect")
        blue = pg.mkColor(ERROR_COLOUR)
        self.errorCurve = self.errorPlot.plot(pen=pg.mkPen(blue, width=1.5), symbol="o", symbolSize=5,
                                              symbolBrush=blue, symbolPen=blue, connect="finite", name="mean error")
        self.frameLines = []
        for plot in (self.countsPlot, self.errorPlot):
            line = pg.InfiniteLine(angle=90, movable=False, pen=pg.mkPen(FRAME_CURSOR_COLOUR, width=1.5,
                                                                         style=Qt.DashLine))
            plot.addItem(line, ignoreBounds=True)
            self.frameLines.append(line)
        widget.scene().sigMouseClicked.connect(self._plot_clicked)

    # -- inputs --------------------------------------------------------------------------------

    def set_scan(self, scan) -> None:
        """Show frames of ``scan`` (a :class:`~utmr.scan.Scan`) in the frame viewer and run the
        chain over it with "Run chain now"."""
        self._scan = scan
        self._update_frame_range()
        self._show_frame()
        self._update_controls()

    def _session_scan_changed(self, scan) -> None:
        """Follow the session's scan; the truth that comes with it (the built-in phantom's own)
        replaces no truth or the previous scan's own, never one the user loaded."""
        self.set_scan(scan)
        truth = self.session.truth
        if truth is not None and (self._truth is None or self._truth_from_scan):
            if self.set_truth(truth, label=self.session.truth_label):
                self._truth_from_scan = True

    def set_params_provider(self, provider: Callable[[], object] | None) -> None:
        """``provider()`` gives the :class:`~utmr.pipeline.Params` for "Run chain now"."""
        self._params_provider = provider
        self._update_controls()

    @property
    def truth(self) -> PointsFile | None:
        return self._truth

    @property
    def runs(self) -> list[Run]:
        return list(self._runs)

    @property
    def scores(self) -> list[RunScore]:
        """Each run's score, in table order."""
        return [run.score for run in self._runs]

    @property
    def cutoff_mm(self) -> float:
        return float(self.cutoffSpin.value())

    @property
    def method(self) -> str:
        return METHODS[self.methodCombo.currentIndex()]

    def set_cutoff(self, cutoff_mm: float) -> None:
        """Match with ``cutoff_mm`` (every run is rescored)."""
        self.cutoffSpin.setValue(float(cutoff_mm))

    def set_method(self, method: str) -> None:
        """Match with ``method`` (``"optimal"`` or ``"greedy"``; every run is rescored)."""
        self.methodCombo.setCurrentIndex(METHODS.index(method))

    def set_truth(self, points: PointsFile, path: str | Path | None = None, *, label: str | None = None) -> bool:
        """Compare against ``points`` (kind truth; read from ``path``, if any; shown as
        ``label`` when given). Runs that do not fit it are removed with a message. True if
        taken; a refusal is shown in a message box."""
        name = str(path) if path is not None else (label or points.scan or "truth")
        if points.kind != "truth":
            dialogs.error(self, "Not a truth file",
                          f"{name}: kind is {points.kind!r}; the truth must be a points file of kind 'truth'")
            return False
        self._truth, self._truth_path = points, (Path(path) if path is not None else None)
        self._truth_from_scan = False
        labelled = sum(f.labelled for f in points.frames)
        shown = label if label is not None else (self._truth_path.name if self._truth_path is not None else name)
        self.truthLabel.setText(f"truth: {shown} ({labelled}/{points.n_frames} frames labelled)")
        self.truthLabel.setToolTip(name)
        self._update_frame_range()
        self.rescore()
        return True

    def load_truth(self, path: str | Path) -> bool:
        """Read the truth file at ``path`` (errors in a message box naming file and field)."""
        try:
            points = load_points(path)
        except PointsFileError as error:
            dialogs.error(self, "Cannot load the truth file", str(error))
            return False
        return self.set_truth(points, path)

    def choose_truth(self) -> None:
        path = dialogs.open_file(self, "Truth points file", self._start_folder(), POINTS_FILTER)
        if path:
            self._remember_folder(path)
            self.load_truth(path)

    def add_detections(self, points: PointsFile, label: str | None = None, path: str | Path | None = None) -> bool:
        """Add ``points`` as a run named ``label`` (default: the file's stem); refused with a
        message box when it does not fit the truth. True if added."""
        if self._truth is None:
            dialogs.error(self, "No truth file", "Load the truth file first.")
            return False
        source = Path(path) if path is not None else None
        name = str(source) if source is not None else (label or "detections")
        base = label or (source.stem if source is not None else "run")
        label = self._unique_label(base)
        try:
            score = self._score(points, label, name)
        except PointsFileError as error:
            dialogs.error(self, "Cannot compare these detections", str(error))
            return False
        self._runs.append(Run(label, points, source, score))
        self._rebuild_table(select=len(self._runs) - 1)
        if points.scan != self._truth.scan:
            self.statusLabel.setText(f"Note: {name} is for scan {points.scan!r}, the truth for {self._truth.scan!r}.")
        return True

    def load_detections(self, path: str | Path, label: str | None = None) -> bool:
        """Read a detections file and add it as a run (errors in a message box)."""
        try:
            points = load_points(path)
        except PointsFileError as error:
            dialogs.error(self, "Cannot load the detections", str(error))
            return False
        return self.add_detections(points, label, path)

    def choose_detections(self) -> None:
        paths = open_files(self, "Detections points files", self._start_folder(), POINTS_FILTER)
        if paths:
            self._remember_folder(paths[0])
        for path in paths:
            self.load_detections(path)

    def remove_run(self, index: int) -> None:
        """Remove run ``index`` (table row)."""
        if 0 <= index < len(self._runs):
            del self._runs[index]
            self._rebuild_table(select=min(index, len(self._runs) - 1))

    def rescore(self) -> None:
        """Score every run again with the truth, cutoff and method shown; runs that no longer
        fit the truth are removed and named in a message box."""
        if self._truth is None:
            return
        kept, refused = [], []
        for run in self._runs:
            name = str(run.path) if run.path is not None else run.label
            try:
                kept.append(Run(run.label, run.detections, run.path, self._score(run.detections, run.label, name)))
            except PointsFileError as error:
                refused.append(str(error))
        self._runs = kept
        self._rebuild_table(select=min(max(self._selected, 0), len(kept) - 1))
        if refused:
            dialogs.error(self, "Runs removed", "These runs do not fit the truth:\n" + "\n".join(refused))

    def _score(self, detections: PointsFile, label: str, name: str) -> RunScore:
        truth_name = str(self._truth_path) if self._truth_path is not None else "truth"
        return score_run(self._truth, detections, cutoff_mm=self.cutoff_mm, method=self.method, label=label,
                         truth_name=truth_name, detections_name=name)

    def _unique_label(self, base: str) -> str:
        taken = {run.label for run in self._runs}
        label, k = base, 2
        while label in taken:
            label, k = f"{base} ({k})", k + 1
        return label

    def _start_folder(self) -> str:
        return self.settings.folder(POINTS_FOLDER) if self.settings is not None else str(Path.home())

    def _remember_folder(self, path: str | Path) -> None:
        if self.settings is not None:
            self.settings.set_folder(POINTS_FOLDER, path)

    # -- running the chain ---------------------------------------------------------------------

    def busy(self) -> bool:
        """True while the chain or the report writer runs."""
        return self._task is not None or self._report_task is not None

    def run_chain(self) -> Task | None:
        """Run the chain over the open scan with the provider's parameters (in a worker) and add
        the detections as a run."""
        if self._task is not None or self._scan is None or self._params_provider is None or self._truth is None:
            return None
        try:
            check_matches_scan(self._truth, self._scan, self._truth_path)
        except PointsFileError as error:
            dialogs.error(self, "The truth does not fit the open scan", str(error))
            return None
        scan, params, detector = self._scan, self._params_provider(), self._detector
        label = f"chain {self.session.preset_title()}" if self.session is not None else "chain"
        task = Task(lambda progress, cancelled: detector(scan, params, progress=progress, cancel=cancelled),
                    "running the chain", self)
        task.progress.connect(self._progress)
        task.succeeded.connect(lambda points: self._chain_done(points, label))
        task.failed.connect(lambda message: dialogs.error(self, "The chain failed", message))
        task.cancelled.connect(lambda: self.statusLabel.setText("Chain run cancelled."))
        task.finished.connect(self._chain_finished)
        self._task = task
        self.progressBar.setRange(0, max(1, scan.n_frames))
        self.progressBar.setValue(0)
        self.progressBar.setVisible(True)
        self.statusLabel.setText(f"Running the chain over {scan.n_frames} frames …")
        self._update_controls()
        task.start()
        return task

    def cancel(self) -> None:
        """Stop the chain run."""
        if self._task is not None:
            self._task.cancel()

    def wait(self, ms: int = 30_000) -> bool:
        """Block until the background jobs' threads end (tests, shutdown); True if they did."""
        return all(task.wait(ms) for task in (self._task, self._report_task) if task is not None)

    def shutdown(self) -> None:
        self.cancel()
        self.wait()

    def image_views(self) -> list:
        return [self.frameView]

    def _progress(self, done: int, total: int) -> None:
        self.progressBar.setRange(0, max(1, total))
        self.progressBar.setValue(done)

    def _chain_done(self, points: PointsFile, label: str) -> None:
        if self.add_detections(points, label):
            self.statusLabel.setText(f"Chain run added as {self._runs[-1].label!r}.")

    def _chain_finished(self) -> None:
        task, self._task = self._task, None
        self.progressBar.setVisible(False)
        if task is not None:
            task.wait()
            task.deleteLater()
        self._update_controls()

    # -- the report ----------------------------------------------------------------------------

    def choose_report_folder(self) -> None:
        folder = dialogs.open_folder(self, "Folder for the report", self._start_folder())
        if folder:
            self.write_report(folder)

    def write_report(self, folder: str | Path) -> Task | None:
        """Write the report of every run into ``folder`` (in a worker), asking before a
        non-empty folder is replaced."""
        if not self._runs or self._report_task is not None:
            return None
        target = Path(folder)
        force = False
        if target.is_dir() and any(target.iterdir()):
            try:
                check_folder_target(target, force=True)
            except UtmrError as error:
                dialogs.error(self, "Cannot write the report there", str(error))
                return None
            if not dialogs.confirm(self, "Replace the folder?",
                                   f"{target} holds files utmr wrote earlier (and nothing else). Replace them with this report?"):
                return None
            force = True
        scores = self.scores
        task = Task(lambda progress, cancelled: write_report(scores, target, force=force), "writing the report", self)
        task.succeeded.connect(lambda path: self.statusLabel.setText(f"Report written to {path}."))
        task.failed.connect(lambda message: dialogs.error(self, "Cannot write the report", message))
        task.finished.connect(self._report_finished)
        self._report_task = task
        self.statusLabel.setText(f"Writing the report to {target} …")
        self._update_controls()
        task.start()
        return task

    def _report_finished(self) -> None:
        task, self._report_task = self._report_task, None
        if task is not None:
            task.wait()
            task.deleteLater()
        self._update_controls()

    # -- table and plots -----------------------------------------------------------------------

    def _rebuild_table(self, select: int) -> None:
        table = self.summaryTable
        tests = run_t_tests(self.scores) if self._runs else ()
        table.blockSignals(True)
        table.setRowCount(len(self._runs))
        first = self._runs[0].label if self._runs else ""
        for row, (run, test) in enumerate(zip(self._runs, tests)):
            t, e, sw = run.score.totals, run.score.error, run.score.normality
            label = QTableWidgetItem(run.label)
            label.setToolTip(str(run.path) if run.path is not None else "from the chain, not saved")
            items = [
                label,
                _number_item(t.n_frames, f"{t.n_frames}" + (f" (+{t.n_skipped} unlabelled)" if t.n_skipped else "")),
                _number_item(t.recall, _percent_cell(t.recall)),
                _number_item(t.precision, _percent_cell(t.precision)),
                _number_item(t.f1, _percent_cell(t.f1)),
                _number_item(e.mean_mm, _mm_cell(e.mean_mm)),
                _number_item(e.sd_mm, _mm_cell(e.sd_mm)),
                _number_item(e.rms_mm, _mm_cell(e.rms_mm)),
                _number_item(e.median_mm, _mm_cell(e.median_mm)),
                _number_item(e.p95_mm, _mm_cell(e.p95_mm)),
                _number_item(e.bias_dx_mm, _mm_cell(e.bias_dx_mm)),
                _number_item(e.bias_dy_mm, _mm_cell(e.bias_dy_mm)),
                _number_item(sw.p_value, f"W {sw.statistic:.3f}, p {sw.p_value:.3g}" if sw.ran else "not run"),
            ]
            items[-1].setToolTip(sw.sentence)
            if test is None:
                welch = _number_item(math.nan, "reference")
                welch.setToolTip("The other runs are compared with this one.")
            else:
                welch = _number_item(test.p_value, f"p {test.p_value:.3g} vs {first}" if test.ran else "not run")
                welch.setToolTip(test.sentence)
            items.append(welch)
            for column, item in enumerate(items):
                table.setItem(row, column, item)
        self._selected = -1
        if 0 <= select < len(self._runs):
            table.selectRow(select)
        table.blockSignals(False)
        self._select(select if 0 <= select < len(self._runs) else -1)
        self.testsText.setMarkdown(runs_table_markdown(self.scores) if self._runs else "")
        self._update_controls()
        self.runs_changed.emit()

    def _table_selection_changed(self) -> None:
        rows = {index.row() for index in self.summaryTable.selectionModel().selectedRows()}
        if rows:
            self._select(min(rows))

    def select_run(self, index: int) -> None:
        """Show run ``index``'s plots and frames."""
        if 0 <= index < len(self._runs):
            self.summaryTable.selectRow(index)
            self._select(index)

    @property
    def selected_run(self) -> Run | None:
        return self._runs[self._selected] if 0 <= self._selected < len(self._runs) else None

    def _select(self, index: int) -> None:
        self._selected = index
        run = self.selected_run
        self._update_per_frame_plot(run)
        self._set_canvas(self.histogramLayout, None if run is None else plots.error_histogram_figure(run.score))
        scatter = None if run is None else plots.error_scatter_figure(run.score)
        self._scatter_score = None if run is None else run.score
        canvas = self._set_canvas(self.scatterLayout, scatter)
        if canvas is not None:
            for collection in scatter.axes[0].collections:
                if isinstance(collection, PathCollection):
                    collection.set_picker(True)
                    collection.set_pickradius(5)
            canvas.mpl_connect("pick_event", self._scatter_picked)
        self._show_frame()
        self._update_controls()

    def _update_per_frame_plot(self, run: Run | None) -> None:
        if run is None:
            for curve in (self.trueCurve, self.correctCurve, self.incorrectCurve, self.errorCurve):
                curve.setData([], [])
            self.countsPlot.setTitle("")
            return
        table = run.score.per_frame
        x = table.frame.astype(float)
        self.trueCurve.setData(x, table.n_truth.astype(float))
        self.correctCurve.setData(x, table.n_correct.astype(float))
        self.incorrectCurve.setData(x, table.n_incorrect.astype(float))
        self.errorCurve.setData(x, table.mean_error_mm, connect="finite")
        self.countsPlot.setTitle(f"{run.label}: per frame ({run.score.method}, cutoff {run.score.cutoff_mm:g} mm)",
                                 color="k", size="10pt")
        self.countsPlot.enableAutoRange()
        self.errorPlot.enableAutoRange(axis="x")
        self.countsPlot.setYRange(0.0, max(1.0, float(table.n_truth.max(initial=0)),
                                           float(table.n_detections.max(initial=0))) * 1.3, padding=0)
        finite = table.mean_error_mm[np.isfinite(table.mean_error_mm)]
        self.errorPlot.setYRange(0.0, (float(finite.max()) if finite.size else 1.0) * 1.1 or 1.0, padding=0)

    def _set_canvas(self, layout, figure) -> FigureCanvasQTAgg | None:
        while layout.count():
            widget = layout.takeAt(0).widget()
            if widget is not None:
                widget.setParent(None)
                widget.deleteLater()
        if figure is None:
            return None
        canvas = FigureCanvasQTAgg(figure)
        layout.addWidget(NavigationToolbar2QT(canvas, self))
        layout.addWidget(canvas)
        return canvas

    def _scatter_picked(self, event) -> None:
        score = self._scatter_score
        if score is not None and len(event.ind):
            self.set_frame(int(score.pairs.frame[int(event.ind[0])]))

    def frame_at_plot_x(self, x: float) -> int | None:
        """The scored frame of the selected run nearest plot position ``x`` (a frame index)."""
        run = self.selected_run
        if run is None or run.score.per_frame.frame.size == 0:
            return None
        frames = run.score.per_frame.frame
        return int(frames[int(np.argmin(np.abs(frames - x)))])

    def _plot_clicked(self, event) -> None:
        if event.button() != Qt.LeftButton:
            return
        position = event.scenePos()
        for plot in (self.countsPlot, self.errorPlot):
            box = plot.getViewBox()
            if box.sceneBoundingRect().contains(position):
                frame = self.frame_at_plot_x(box.mapSceneToView(position).x())
                if frame is not None:
                    self.set_frame(frame)
                return

    # -- frame viewer --------------------------------------------------------------------------

    @property
    def frame(self) -> int:
        return self._frame

    def n_frames(self) -> int:
        if self._truth is not None:
            return self._truth.n_frames
        return self._scan.n_frames if self._scan is not None else 0

    def _update_frame_range(self) -> None:
        last = max(0, self.n_frames() - 1)
        for widget in (self.frameSlider, self.frameSpin):
            widget.blockSignals(True)
            widget.setRange(0, last)
            widget.setValue(min(self._frame, last))
            widget.blockSignals(False)
        self._frame = min(self._frame, last)

    def set_frame(self, index: int) -> None:
        """Show frame ``index`` (0-based) with the selected run's marks."""
        index = int(min(max(index, 0), max(0, self.n_frames() - 1)))
        for widget in (self.frameSlider, self.frameSpin):
            if widget.value() != index:
                widget.blockSignals(True)
                widget.setValue(index)
                widget.blockSignals(False)
        changed = index != self._frame
        self._frame = index
        self._show_frame()
        if changed:
            self.frame_changed.emit(index)

    def bad_frames(self) -> np.ndarray:
        """Scored frames of the selected run with a missed or incorrect point."""
        run = self.selected_run
        if run is None:
            return np.zeros(0, dtype=np.int64)
        table = run.score.per_frame
        return table.frame[(table.n_missed + table.n_incorrect) > 0]

    def jump_bad(self, direction: int) -> None:
        """Show the previous (``-1``) or next (``+1``) frame with a mistake, if any."""
        bad = self.bad_frames()
        candidates = bad[bad < self._frame] if direction < 0 else bad[bad > self._frame]
        if candidates.size:
            self.set_frame(int(candidates[-1] if direction < 0 else candidates[0]))

    def scan_fits(self) -> bool:
        """True if the open scan matches the truth (so its frames are shown under the points)."""
        if self._scan is None:
            return False
        if self._truth is None:
            return True
        try:
            check_matches_scan(self._truth, self._scan)
        except PointsFileError:
            return False
        return True

    def frame_status(self, index: int) -> PointStatus | None:
        """The selected run's marks on frame ``index``; None when unscored or without a run."""
        run = self.selected_run
        if run is None:
            return None
        score = next((f for f in run.score.frames if f.frame == index), None)
        if score is None:
            return None
        return PointStatus.from_score(index, self._truth.frames[index].points,
                                      run.detections.frames[index].points, score)

    def _frame_image(self, index: int) -> np.ndarray | None:
        if self.scan_fits() and index < self._scan.n_frames:
            return self._scan.display(index)
        if self._truth is not None:
            width, height = self._truth.image_size
            return np.zeros((height, width), dtype=np.uint8)
        return None

    def _show_frame(self) -> None:
        index = self._frame
        image = self._frame_image(index)
        self.frameView.set_image(image)
        for line in self.frameLines:
            line.setValue(index)
        status = self.frame_status(index)
        draw_point_status(self.frameView, status)
        self.frameInfoLabel.setText(self._frame_text(index, status))

    def _frame_text(self, index: int, status: PointStatus | None) -> str:
        if self._truth is None:
            return "Load a truth file and detections to see the frames."
        frame = self._truth.frames[index]
        source = f" · {frame.source}" if frame.source else ""
        where = "" if self.scan_fits() else " (no matching scan open: points on a blank frame)"
        run = self.selected_run
        if run is None:
            return f"frame {index}{source}: {len(frame.points)} true points{where}"
        if not frame.labelled or status is None:
            return f"frame {index}{source}: not labelled in the truth, not scored{where}"
        mean = mm_text(float(status.error_mm.mean()) if status.error_mm.size else math.nan)
        return (f"<b>{run.label}</b>, frame {index}{source}: {len(frame.points)} true — "
                f"{len(status.correct_detection_xy)} correct, {len(status.missed_xy)} missed, "
                f"{len(status.incorrect_xy)} incorrect; mean error {mean}{where}")

    # -- state ---------------------------------------------------------------------------------

    def _update_controls(self) -> None:
        running = self._task is not None
        has_truth = self._truth is not None
        self.addDetectionsButton.setEnabled(has_truth)
        self.runChainButton.setEnabled(has_truth and not running and self._scan is not None
                                       and self._params_provider is not None)
        self.runChainButton.setToolTip(
            "Run the chain with the current parameters over the open scan and add the result as a run"
            if self._scan is not None else "Open a scan (the truth's) to run the chain over it")
        self.cancelButton.setEnabled(running)
        self.removeRunButton.setEnabled(self.selected_run is not None)
        self.writeReportButton.setEnabled(bool(self._runs) and self._report_task is None)
        has_bad = self.bad_frames().size > 0
        self.previousBadButton.setEnabled(has_bad)
        self.nextBadButton.setEnabled(has_bad)
