"""The live score while tuning: recall, precision and mean error against a truth file.

Two parts. :class:`LiveScore` (no Qt) holds a truth :class:`~utmr.points.PointsFile` with the
cutoff (mm) and matching method, and scores one frame's markers (:meth:`LiveScore.frame_score`,
:meth:`LiveScore.point_status`) or a whole run (:meth:`LiveScore.run_score`) through
:mod:`utmr.compare`, the one scoring module. :class:`LiveScorePanel` is the player page's
panel: it shows the current frame's score (updated at once by :meth:`LiveScorePanel.frame_result`)
and the whole scan's (re-run in the background by :meth:`LiveScorePanel.params_changed`), and
emits ``statuses_changed`` so the player's overlay can mark each point correct, missed or
incorrect (:func:`draw_point_status`, also used by the comparison page).

Latest wins for the whole-scan run: a parameter change while a run is going cancels it, a change
waiting to start is replaced by a newer one, and each result carries the sequence number and
parameters it was computed for; a result that is not the newest request's is dropped.

Points are ``[x, y]`` pixels of the scan's matrix (x = column, y = row); errors in mm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PyQt5.QtCore import Qt, pyqtSignal
from PyQt5.QtWidgets import (
    QDoubleSpinBox,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from utmr.compare import DEFAULT_CUTOFF_MM, FrameScore, RunScore, score_frame, score_run
from utmr.compare.matching import as_points
from utmr.gui import dialogs
from utmr.gui.workers import Task
from utmr.pipeline import detect_scan
from utmr.points import PointsFile, PointsFileError, check_matches_scan, load_points

CORRECT_COLOUR = "#2ca02c"
MISSED_COLOUR = "#ff9f1a"
INCORRECT_COLOUR = "#e8242b"
STATUS_LAYER = "score"
POINTS_FOLDER = "detections"
"""The :class:`~utmr.gui.settings.Settings` folder kind remembered for points files."""
POINTS_FILTER = "Points files (*.json);;All files (*)"
TRUTH_FILE_NAME = "truth.json"
"""A truth file of this name in a scan's folder is loaded with the scan (``utmr demo`` writes one)."""


# ---------------------------------------------------------------------------------------------
# Without Qt


@dataclass(frozen=True, eq=False)
class PointStatus:
    """The points of one frame sorted for drawing. Arrays are ``(k, 2)`` ``[x, y]`` px.

    ``correct_truth_xy[i]`` and ``correct_detection_xy[i]`` form matched pair ``i`` with
    distance ``error_mm[i]``; ``missed_xy`` are truth points without a detection and
    ``incorrect_xy`` detections without a truth point.
    """

    frame: int
    correct_truth_xy: np.ndarray
    correct_detection_xy: np.ndarray
    error_mm: np.ndarray
    missed_xy: np.ndarray
    incorrect_xy: np.ndarray

    @classmethod
    def from_score(cls, frame: int, truth_xy, detections_xy, score: FrameScore) -> "PointStatus":
        """The status of every point of ``score`` (from :func:`~utmr.compare.score_frame` on
        ``truth_xy`` and ``detections_xy``)."""
        truth = as_points(truth_xy, "truth")
        detections = as_points(detections_xy, "detections")
        match = score.match
        return cls(
            frame=int(frame),
            correct_truth_xy=truth[match.truth_index].reshape(-1, 2),
            correct_detection_xy=detections[match.detection_index].reshape(-1, 2),
            error_mm=np.asarray(match.error_mm, dtype=np.float64),
            missed_xy=truth[match.missed].reshape(-1, 2),
            incorrect_xy=detections[match.incorrect].reshape(-1, 2),
        )


class LiveScore:
    """Scores detections against ``truth`` (a points file of kind truth).

    ``cutoff_mm``: longest distance in mm at which a detection still matches a truth point;
    ``method``: ``"optimal"`` or ``"greedy"`` (:func:`utmr.compare.match_frame`). Frames marked
    ``"unlabelled"`` in the truth have no score.
    """

    def __init__(self, truth: PointsFile, *, cutoff_mm: float = DEFAULT_CUTOFF_MM, method: str = "optimal",
                 name: str = "truth"):
        if truth.kind != "truth":
            raise PointsFileError(f"{name}: kind is {truth.kind!r}; the live score needs a truth file")
        self.truth = truth
        self.cutoff_mm = float(cutoff_mm)
        self.method = method
        self.name = name

    def labelled(self, frame_index: int) -> bool:
        """True if the truth has frame ``frame_index`` and it is labelled."""
        return 0 <= frame_index < self.truth.n_frames and self.truth.frames[frame_index].labelled

    def frame_score(self, frame_index: int, markers_xy) -> FrameScore | None:
        """The score of ``markers_xy`` (``(d, 2)`` px) on frame ``frame_index``; None when the
        frame is unlabelled or outside the truth."""
        if not self.labelled(frame_index):
            return None
        return score_frame(self.truth.frames[frame_index].points, markers_xy,
                           spacing_mm=self.truth.pixel_spacing_mm, cutoff_mm=self.cutoff_mm,
                           method=self.method, frame=frame_index)

    def point_status(self, frame_index: int, markers_xy) -> PointStatus | None:
        """Which truth points of frame ``frame_index`` are missed and which of ``markers_xy``
        are correct or incorrect; None when the frame is unlabelled."""
        score = self.frame_score(frame_index, markers_xy)
        if score is None:
            return None
        return PointStatus.from_score(frame_index, self.truth.frames[frame_index].points, markers_xy, score)

    def run_score(self, detections: PointsFile | Sequence, *, label: str = "live",
                  detections_name: str = "detections") -> RunScore:
        """The whole run's score (:func:`utmr.compare.score_run`)."""
        return score_run(self.truth, detections, cutoff_mm=self.cutoff_mm, method=self.method, label=label,
                         truth_name=self.name, detections_name=detections_name)


@dataclass(frozen=True, eq=False)
class ScanResult:
    """A whole-scan run of the live score: request number ``seq``, the ``params`` the
    ``detections`` were computed with, and their ``score``."""

    seq: int
    params: object
    detections: PointsFile
    score: RunScore


def result_points(result) -> np.ndarray:
    """The points a detections file records for a chain result (a
    :class:`~utmr.pipeline.FrameResult`), as :func:`~utmr.pipeline.detect_scan` writes them:
    ``(k, 2)`` ``[x, y]`` px. Pass these to :meth:`LiveScorePanel.frame_result` so the frame's
    score agrees with the whole scan's."""
    return as_points(np.asarray(result.to_frame_entry()["points"], dtype=np.float64).reshape(-1, 2), "points")


def same_scan(a, b) -> bool:
    """True if scans ``a`` and ``b`` are the same series (same name and path), e.g. one shown
    with another window."""
    return a is b or (a.name == b.name and a.path == b.path)


def truth_beside(scan) -> Path | None:
    """``truth.json`` in the folder ``scan`` was read from (:data:`TRUTH_FILE_NAME`), if there."""
    folder = getattr(scan, "path", None)
    if folder is None or not Path(folder).is_dir():
        return None
    candidate = Path(folder) / TRUTH_FILE_NAME
    return candidate if candidate.is_file() else None


def percent_text(value: float) -> str:
    """``0.875`` -> ``"87.5 %"``; NaN -> ``"—"``."""
    return "—" if not math.isfinite(value) else f"{100.0 * value:.1f} %"


def mm_text(value: float) -> str:
    """``0.4213`` -> ``"0.42 mm"``; NaN -> ``"—"``."""
    return "—" if not math.isfinite(value) else f"{value:.2f} mm"


# ---------------------------------------------------------------------------------------------
# Drawing


def draw_point_status(view, status: PointStatus | None, *, layer: str = STATUS_LAYER, pairs: bool = True) -> None:
    """Mark the points of ``status`` on ``view`` (an :class:`~utmr.gui.image_view.ImageView`) in
    ``layer``, replacing what the layer held: correct detections as green circles (with a line
    to their truth point when ``pairs``), missed truth points as orange dashed rings, incorrect
    detections as red crosses. ``None`` clears the layer."""
    view.clear_layer(layer)
    if status is None:
        return
    if pairs:
        for truth_xy, det_xy in zip(status.correct_truth_xy, status.correct_detection_xy):
            view.add_polyline(np.array([truth_xy, det_xy]), layer=layer, color=CORRECT_COLOUR, width_px=1.0, z=19.0)
    view.add_points(status.correct_detection_xy, layer=layer, color=CORRECT_COLOUR, shape="circle",
                    size_px=12.0, width_px=2.0, z=20.0)
    view.add_points(status.missed_xy, layer=layer, color=MISSED_COLOUR, shape="circle", size_px=18.0,
                    width_px=2.0, dashed=True, z=20.0)
    view.add_points(status.incorrect_xy, layer=layer, color=INCORRECT_COLOUR, shape="cross", size_px=11.0,
                    width_px=2.0, z=20.0)


def legend_html() -> str:
    """A one-line legend of :func:`draw_point_status`'s marks (rich text)."""
    return (f'<span style="color:{CORRECT_COLOUR}">&#9675; correct</span> &nbsp; '
            f'<span style="color:{MISSED_COLOUR}">&#9676; missed</span> &nbsp; '
            f'<span style="color:{INCORRECT_COLOUR}">&#10005; incorrect</span>')


# ---------------------------------------------------------------------------------------------
# The panel

Detector = Callable[..., PointsFile]


@dataclass(frozen=True, eq=False)
class _Request:
    seq: int
    scan: object
    params: object
    live: LiveScore


class LiveScorePanel(QWidget):
    """Live score of the player page (see the module docstring).

    ``detector(scan, params, *, progress, cancel) -> PointsFile`` runs the chain over a scan
    (default :func:`utmr.pipeline.detect_scan`; tests pass a fake). ``settings`` (a
    :class:`~utmr.gui.settings.Settings`) remembers the folder of the truth file.

    Signals: ``statuses_changed(PointStatus | None)`` after each :meth:`frame_result` (None:
    nothing to mark), ``scan_score_changed(ScanResult | None)`` when a whole-scan score is shown
    or cleared, ``truth_changed(object)`` with the truth points file or None.
    """

    statuses_changed = pyqtSignal(object)
    scan_score_changed = pyqtSignal(object)
    truth_changed = pyqtSignal(object)

    def __init__(self, settings=None, parent: QWidget | None = None, *, detector: Detector = detect_scan):
        super().__init__(parent)
        self.settings = settings
        self._detector = detector
        self._scan = None
        self._params = None
        self._live: LiveScore | None = None
        self._truth_path: Path | None = None
        self._truth_label: str | None = None
        self._seq = 0
        self._pending: _Request | None = None
        self._task: Task | None = None
        self._frame: tuple[int, np.ndarray] | None = None
        self.frame_score: FrameScore | None = None
        self.point_status: PointStatus | None = None
        self.scan_result: ScanResult | None = None
        self.dropped = 0
        """Whole-scan results dropped because a newer request had been made."""
        self._build()
        self._show_progress(None)
        self._show_truth_state()

    # -- layout --------------------------------------------------------------------------------

    def _build(self) -> None:
        box = QGroupBox("Live score against truth", self)
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        outer.addWidget(box)
        layout = QVBoxLayout(box)

        top = QHBoxLayout()
        self.truthButton = QPushButton("Truth…")
        self.truthButton.setObjectName("liveTruthButton")
        self.truthButton.setToolTip("Load a truth points file for this scan")
        self.truthButton.clicked.connect(self.choose_truth)
        self.clearButton = QPushButton("Clear")
        self.clearButton.setObjectName("liveClearButton")
        self.clearButton.setToolTip("Stop scoring against the truth")
        self.clearButton.clicked.connect(self.clear_truth)
        self.cutoffSpin = QDoubleSpinBox()
        self.cutoffSpin.setObjectName("liveCutoffSpin")
        self.cutoffSpin.setRange(0.1, 100.0)
        self.cutoffSpin.setDecimals(1)
        self.cutoffSpin.setSingleStep(0.5)
        self.cutoffSpin.setValue(DEFAULT_CUTOFF_MM)
        self.cutoffSpin.setSuffix(" mm")
        self.cutoffSpin.setPrefix("cutoff ")
        self.cutoffSpin.setToolTip("Longest distance at which a detection still matches a truth point")
        self.cutoffSpin.valueChanged.connect(self.set_cutoff)
        top.addWidget(self.truthButton)
        top.addWidget(self.clearButton)
        top.addStretch(1)
        top.addWidget(self.cutoffSpin)
        layout.addLayout(top)

        self.truthLabel = QLabel()
        self.truthLabel.setObjectName("liveTruthLabel")
        self.truthLabel.setWordWrap(True)
        self.truthLabel.setTextInteractionFlags(Qt.TextSelectableByMouse)
        layout.addWidget(self.truthLabel)

        grid = QGridLayout()
        grid.setHorizontalSpacing(14)
        for column, title in enumerate(("", "recall", "precision", "mean error"), start=0):
            header = QLabel(f"<b>{title}</b>")
            header.setAlignment(Qt.AlignRight | Qt.AlignVCenter)
            grid.addWidget(header, 0, column)
        self.frameTitle = QLabel("this frame")
        self.scanTitle = QLabel("whole scan")
        grid.addWidget(self.frameTitle, 1, 0)
        grid.addWidget(self.scanTitle, 2, 0)
        self.frameRecall, self.framePrecision, self.frameError = self._value_labels(grid, 1, "frame")
        self.scanRecall, self.scanPrecision, self.scanError = self._value_labels(grid, 2, "scan")
        layout.addLayout(grid)

        self.frameDetail = QLabel()
        self.frameDetail.setObjectName("liveFrameDetail")
        self.frameDetail.setWordWrap(True)
        self.scanDetail = QLabel()
        self.scanDetail.setObjectName("liveScanDetail")
        self.scanDetail.setWordWrap(True)
        legend = QLabel(legend_html())
        legend.setTextFormat(Qt.RichText)
        layout.addWidget(self.frameDetail)
        layout.addWidget(self.scanDetail)
        self.progressBar = QProgressBar()
        self.progressBar.setObjectName("liveProgress")
        self.progressBar.setMaximumHeight(16)
        layout.addWidget(self.progressBar)
        layout.addWidget(legend)
        layout.addStretch(1)

    def _value_labels(self, grid: QGridLayout, row: int, prefix: str) -> tuple[QLabel, QLabel, QLabel]:
        labels = []
        for column, name in enumerate(("Recall", "Precision", "Error"), start=1):
            label = QLabel("—")
            label.setObjectName(f"{prefix}{name}Label")
            label.setAlignment(Qt.AlignRight | Qt.AlignVCenter)
            label.setTextInteractionFlags(Qt.TextSelectableByMouse)
            grid.addWidget(label, row, column)
            labels.append(label)
        return labels[0], labels[1], labels[2]

    # -- inputs --------------------------------------------------------------------------------

    @property
    def live(self) -> LiveScore | None:
        """The scorer (truth, cutoff, method), or None without a truth file."""
        return self._live

    def set_scan(self, scan, truth: PointsFile | None = None, truth_label: str | None = None) -> None:
        """Follow ``scan`` (a :class:`~utmr.scan.Scan`) and clear the scores shown.

        ``truth`` is a truth that comes with the scan itself (the built-in phantom's own, named
        ``truth_label`` in the panel); it is scored against at once. Otherwise the truth is kept
        for the same scan (same name and path, e.g. after a window change) if it still fits,
        else dropped with a message; and without a truth, a ``truth.json`` in the scan's folder
        (as ``utmr demo`` writes) is loaded when it fits.
        """
        same = self._scan is not None and scan is not None and same_scan(self._scan, scan)
        self._scan = scan
        self._frame = None
        self._cancel_runs()
        self._set_scan_result(None)
        self._set_frame_score(None, None)
        if truth is not None and scan is not None:
            self.set_truth(truth, label=truth_label)
            return
        if self._live is not None and not same:
            self._drop_truth("")
        if self._live is not None and scan is not None:
            try:
                check_matches_scan(self._live.truth, scan, self._truth_path)
            except PointsFileError as error:
                self._drop_truth(f"Truth dropped: {error}")
                return
        found = truth_beside(scan) if self._live is None and scan is not None else None
        if found is not None and self.load_truth(found):
            return
        self._show_truth_state()
        self._request_scan_run()

    def set_truth(self, points: PointsFile | None, path: str | Path | None = None, *,
                  label: str | None = None) -> bool:
        """Score against ``points`` (a truth points file read from ``path``, if any, shown as
        ``label`` when given, e.g. "the phantom's own truth"); None clears. Refused, with the
        reason shown in the panel, if it is not a truth file or does not match the scan
        (:func:`utmr.points.check_matches_scan`). True if taken."""
        if points is None:
            self.clear_truth()
            return True
        name = str(path) if path is not None else (label or points.scan or "truth")
        try:
            live = LiveScore(points, cutoff_mm=self.cutoffSpin.value(), name=name)
            if self._scan is not None:
                check_matches_scan(points, self._scan, path)
        except PointsFileError as error:
            self._show_message(str(error), error=True)
            return False
        self._live = live
        self._truth_path = Path(path) if path is not None else None
        self._truth_label = label
        self._show_truth_state()
        self.truth_changed.emit(points)
        self._rescore_frame()
        self._set_scan_result(None)
        self._request_scan_run()
        return True

    def load_truth(self, path: str | Path) -> bool:
        """Read the truth file at ``path`` and :meth:`set_truth` it; a bad file's message (file
        and field) is shown in the panel. True if taken."""
        try:
            points = load_points(path)
        except PointsFileError as error:
            self._show_message(str(error), error=True)
            return False
        return self.set_truth(points, path)

    def choose_truth(self) -> None:
        """Ask for a truth file and load it."""
        start = self.settings.folder(POINTS_FOLDER) if self.settings is not None else str(Path.home())
        path = dialogs.open_file(self, "Truth points file for this scan", start, POINTS_FILTER)
        if path:
            if self.settings is not None:
                self.settings.set_folder(POINTS_FOLDER, path)
            self.load_truth(path)

    def clear_truth(self) -> None:
        """Stop scoring."""
        self._drop_truth("")

    def set_cutoff(self, cutoff_mm: float) -> None:
        """Use ``cutoff_mm`` from now on; the frame and scan scores are recomputed."""
        if abs(self.cutoffSpin.value() - cutoff_mm) > 1e-9:
            self.cutoffSpin.setValue(cutoff_mm)
            return
        if self._live is None:
            return
        self._live = LiveScore(self._live.truth, cutoff_mm=cutoff_mm, method=self._live.method, name=self._live.name)
        self._rescore_frame()
        result = self.scan_result
        if self.busy():
            self._request_scan_run()
        elif result is not None:
            self._set_scan_result(ScanResult(result.seq, result.params, result.detections,
                                             self._live.run_score(result.detections)))

    def frame_result(self, frame_index: int, markers_xy) -> None:
        """The chain's points (``(m, 2)`` px, :func:`result_points` of its result) for frame
        ``frame_index`` with the current parameters: the frame's score updates at once and
        ``statuses_changed`` is emitted."""
        self._frame = (int(frame_index), as_points(markers_xy, "markers"))
        self._rescore_frame()

    def params_changed(self, params) -> None:
        """The parameters changed: re-run the whole scan in the background (latest wins)."""
        self._params = params
        self._request_scan_run()

    # -- frame score ---------------------------------------------------------------------------

    def _rescore_frame(self) -> None:
        if self._live is None or self._frame is None:
            self._set_frame_score(None, None)
            return
        index, markers = self._frame
        score = self._live.frame_score(index, markers)
        status = None if score is None else PointStatus.from_score(
            index, self._live.truth.frames[index].points, markers, score)
        self._set_frame_score(score, status, index)

    def _set_frame_score(self, score: FrameScore | None, status: PointStatus | None, index: int | None = None) -> None:
        self.frame_score, self.point_status = score, status
        if score is None:
            for label in (self.frameRecall, self.framePrecision, self.frameError):
                label.setText("—")
            unlabelled = self._live is not None and index is not None
            self.frameDetail.setText("this frame is not labelled in the truth" if unlabelled else "")
        else:
            self.frameRecall.setText(percent_text(score.recall))
            self.framePrecision.setText(percent_text(score.precision))
            self.frameError.setText(mm_text(score.mean_error_mm))
            self.frameDetail.setText(f"this frame: {score.n_correct} correct, {score.n_missed} missed, "
                                     f"{score.n_incorrect} incorrect of {score.n_truth} true")
        self.statuses_changed.emit(status)

    # -- whole-scan runs (latest wins) ---------------------------------------------------------

    def busy(self) -> bool:
        """True while a whole-scan run is going or waiting to start."""
        return self._task is not None or self._pending is not None

    def wait(self, ms: int = 30_000) -> bool:
        """Block (without handling events) until the running whole-scan run's thread ends;
        True if it ended. Its result arrives with the next event processing."""
        task = self._task
        return True if task is None else task.wait(ms)

    def shutdown(self) -> None:
        """Cancel any run and wait for its thread (before the window closes)."""
        self._cancel_runs()
        self.wait()

    def _request_scan_run(self) -> None:
        if self._live is None or self._scan is None or self._params is None:
            return
        self._seq += 1
        self._pending = _Request(self._seq, self._scan, self._params, self._live)
        self.scanDetail.setText("whole scan: waiting for the run with the current parameters …")
        if self._task is not None:
            self._task.cancel()
        else:
            self._start_pending()

    def _start_pending(self) -> None:
        request, self._pending = self._pending, None
        if request is None:
            return
        detector = self._detector

        def job(progress, cancelled):
            detections = detector(request.scan, request.params, progress=progress, cancel=cancelled)
            return detections, request.live.run_score(detections)

        task = Task(job, "live score", self)
        task.progress.connect(lambda done, total, seq=request.seq: self._progress(seq, done, total))
        task.succeeded.connect(lambda result, r=request: self._run_done(r, result))
        task.failed.connect(lambda message, r=request: self._run_failed(r, message))
        task.finished.connect(self._task_finished)
        self._task = task
        self._show_progress(0, request.scan.n_frames)
        self.scanDetail.setText("whole scan: running with the current parameters …")
        task.start()

    def _progress(self, seq: int, done: int, total: int) -> None:
        if seq == self._seq:
            self._show_progress(done, total)

    def _show_progress(self, done: int | None, total: int = 0) -> None:
        """The bar: ``done`` of ``total`` frames of the whole-scan run, or idle (empty, no
        text) when ``done`` is None."""
        bar = self.progressBar
        if done is None:
            bar.setRange(0, 1)
            bar.setValue(0)
            bar.setTextVisible(False)
            bar.setToolTip("No whole-scan run: load a truth file to score every frame")
            return
        total = max(1, int(total))
        bar.setRange(0, total)
        bar.setValue(min(int(done), total))
        bar.setTextVisible(True)
        bar.setFormat(f"{min(int(done), total)}/{total} frames" + (" scored" if done >= total else ""))
        bar.setToolTip("Whole-scan run with the current parameters")

    def _run_done(self, request: _Request, result) -> None:
        if request.seq != self._seq:
            self.dropped += 1
            return
        detections, score = result
        self._set_scan_result(ScanResult(request.seq, request.params, detections, score))

    def _run_failed(self, request: _Request, message: str) -> None:
        if request.seq == self._seq:
            self._set_scan_result(None)
            self._show_message(f"whole scan: {message}", error=True, target=self.scanDetail)

    def _task_finished(self) -> None:
        task, self._task = self._task, None
        if task is not None:
            task.wait()
            task.deleteLater()
        if self._pending is not None:
            self._start_pending()

    def _cancel_runs(self) -> None:
        self._seq += 1
        self._pending = None
        if self._task is not None:
            self._task.cancel()

    def _set_scan_result(self, result: ScanResult | None) -> None:
        self.scan_result = result
        if result is None:
            for label in (self.scanRecall, self.scanPrecision, self.scanError):
                label.setText("—")
            self.scanDetail.setText("")
            self._show_progress(None)
        else:
            t, e = result.score.totals, result.score.error
            self.scanRecall.setText(percent_text(t.recall))
            self.scanPrecision.setText(percent_text(t.precision))
            self.scanError.setText(mm_text(e.mean_mm))
            skipped = f", {t.n_skipped} unlabelled skipped" if t.n_skipped else ""
            self.scanDetail.setText(f"whole scan ({t.n_frames} frames{skipped}): {t.n_correct} correct, "
                                    f"{t.n_missed} missed, {t.n_incorrect} incorrect; F1 {percent_text(t.f1)}")
            self._show_progress(result.detections.n_frames, result.detections.n_frames)
        self.scan_score_changed.emit(result)

    # -- messages ------------------------------------------------------------------------------

    def _drop_truth(self, message: str) -> None:
        self._live = None
        self._truth_path = None
        self._truth_label = None
        self._cancel_runs()
        self._set_scan_result(None)
        self._set_frame_score(None, None)
        self._show_truth_state()
        if message:
            self._show_message(message, error=True)
        self.truth_changed.emit(None)

    def _show_truth_state(self) -> None:
        self.clearButton.setEnabled(self._live is not None)
        self.progressBar.setVisible(self._live is not None)  # without a truth nothing is ever run
        self.truthLabel.setStyleSheet("")
        if self._live is None:
            self.truthLabel.setText("No truth file: load one to score the detections while tuning.")
            return
        truth = self._live.truth
        labelled = sum(f.labelled for f in truth.frames)
        points = sum(len(f.points) for f in truth.frames if f.labelled)
        if self._truth_label is not None:
            name = self._truth_label
        else:
            name = self._truth_path.name if self._truth_path is not None else (truth.scan or "truth in memory")
        self.truthLabel.setText(f"truth: {name} ({labelled}/{truth.n_frames} frames labelled, {points} points)")
        self.truthLabel.setToolTip(str(self._truth_path) if self._truth_path is not None else "")

    def _show_message(self, text: str, *, error: bool = False, target: QLabel | None = None) -> None:
        label = target or self.truthLabel
        label.setText(text)
        label.setStyleSheet("color: #c0392b;" if error else "")


__all__ = [
    "CORRECT_COLOUR",
    "INCORRECT_COLOUR",
    "MISSED_COLOUR",
    "LiveScore",
    "LiveScorePanel",
    "PointStatus",
    "ScanResult",
    "draw_point_status",
    "legend_html",
    "mm_text",
    "percent_text",
    "result_points",
    "same_scan",
    "truth_beside",
]

