"""The label visualiser: play or scrub through a scan with its truth points drawn, optionally
against a detections file, and a plot of point positions over time.

With both files loaded every labelled frame is matched by :func:`utmr.compare.matching.match_frame`
(the comparison's own matching, cut-off in mm, optimal or greedy) and points are coloured:
truth matched (green circle) or missed (red circle), detections matched (green plus) or false
(magenta cross); matched pairs are joined by a thin line. Frames the truth leaves unlabelled are
not scored: their points are drawn gray and the plot shades them. The plot (pyqtgraph) shows x
(column) and y (row) of every point against the frame index, so jumps and gaps stand out;
clicking it goes to that frame. The layout is ``qt_ui/visualiser.ui``.

Keys: Space play / pause, Left / Right step, Home / End first / last frame; the image view's
own keys (Ctrl+wheel, + / -, F, 1, middle drag) as everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyqtgraph as pg
from PyQt5 import uic
from PyQt5.QtCore import Qt, QTimer, pyqtSignal
from PyQt5.QtGui import QKeySequence
from PyQt5.QtWidgets import QShortcut, QWidget

from utmr.compare.matching import METHODS, match_frame
from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.points import PointsFile, check_matches_scan, load_points
from utmr.resources import ui_path
from utmr.scan import Scan

MATCHED, MISSED, FALSE = "matched", "missed", "false"
TRUTH, DETECTION, UNSCORED = "truth", "detection", "unscored"

COLORS = {
    MATCHED: (40, 220, 40),
    MISSED: (255, 60, 60),
    FALSE: (255, 0, 255),
    TRUTH: (255, 220, 0),
    DETECTION: (0, 200, 255),
    UNSCORED: (150, 150, 150),
}


@dataclass(frozen=True)
class FrameMarks:
    """How one frame's points are drawn: a status per truth point and per detection
    (``matched``, ``missed``, ``false``; ``truth``/``detection`` when the other file is absent;
    ``unscored`` on an unlabelled truth frame) and the matched pairs (truth, detection index)."""

    truth_xy: np.ndarray
    truth_status: tuple[str, ...]
    detection_xy: np.ndarray
    detection_status: tuple[str, ...]
    pairs: tuple[tuple[int, int], ...]
    labelled: bool


def classify_frames(
    truth: PointsFile | None,
    detections: PointsFile | None,
    *,
    spacing_mm,
    cutoff_mm: float = 5.0,
    method: str = "optimal",
    n_frames: int | None = None,
) -> list[FrameMarks]:
    """:class:`FrameMarks` for every frame, matching as the comparison does (cut-off in mm)."""
    n = n_frames if n_frames is not None else (truth or detections).n_frames
    out = []
    for i in range(n):
        t = truth.frames[i] if truth is not None else None
        d = detections.frames[i] if detections is not None else None
        txy = t.points if t is not None else np.zeros((0, 2))
        dxy = d.points if d is not None else np.zeros((0, 2))
        labelled = t is None or t.labelled
        pairs: tuple[tuple[int, int], ...] = ()
        if t is not None and not t.labelled:
            ts, ds = (UNSCORED,) * len(txy), (UNSCORED,) * len(dxy)
        elif t is None:
            ts, ds = (), (DETECTION,) * len(dxy)
        elif d is None:
            ts, ds = (TRUTH,) * len(txy), ()
        else:
            match = match_frame(txy, dxy, spacing_mm=spacing_mm, cutoff_mm=cutoff_mm, method=method)
            truth_status = [MISSED] * len(txy)
            det_status = [FALSE] * len(dxy)
            for ti, di in zip(match.truth_index, match.detection_index):
                truth_status[int(ti)] = MATCHED
                det_status[int(di)] = MATCHED
            ts, ds = tuple(truth_status), tuple(det_status)
            pairs = tuple((int(a), int(b)) for a, b in zip(match.truth_index, match.detection_index))
        out.append(FrameMarks(txy.copy(), ts, dxy.copy(), ds, pairs, labelled))
    return out


def _runs(flags: list[bool]) -> list[tuple[int, int]]:
    """``(first, last)`` index of each run of True values."""
    runs, start = [], None
    for i, flag in enumerate(flags + [False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            runs.append((start, i - 1))
            start = None
    return runs


def _legend_html() -> str:
    def swatch(status, text):
        r, g, b = COLORS[status]
        return f"<span style='color:rgb({r},{g},{b})'>&#9679;</span> {text}"

    return "&nbsp; ".join(
        (
            swatch(MATCHED, "matched"),
            swatch(MISSED, "missed (truth ○)"),
            swatch(FALSE, "false (detection ×)"),
            swatch(UNSCORED, "unlabelled frame"),
        )
    )


class VisualiserWidget(QWidget):
    """Playback of a scan with truth and detections drawn (see the module docstring).

    Signals: ``frame_changed(int)``, ``cursor_moved(x, y)`` (image px) for a status bar.
    """

    frame_changed = pyqtSignal(int)
    cursor_moved = pyqtSignal(float, float)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        uic.loadUi(str(ui_path("visualiser")), self)
        self.scan: Scan | None = None
        self.truth: PointsFile | None = None
        self.detections: PointsFile | None = None
        self.truth_path: Path | None = None
        self.detections_path: Path | None = None
        self.marks: list[FrameMarks] = []
        self.frame = 0
        self._updating = False
        self.timer = QTimer(self)
        self.timer.timeout.connect(self._tick)
        self.methodCombo.addItems(list(METHODS))
        self.legendLabel.setText(_legend_html())
        self.splitter.setStretchFactor(0, 3)
        self.splitter.setStretchFactor(1, 2)
        self._sized = False
        self._make_plots()
        self.truthButton.clicked.connect(self.truth_dialog)
        self.detectionsButton.clicked.connect(self.detections_dialog)
        self.cutoffSpin.valueChanged.connect(lambda _: self._rescore())
        self.methodCombo.currentIndexChanged.connect(lambda _: self._rescore())
        self.playButton.clicked.connect(self.toggle_play)
        self.frameSlider.valueChanged.connect(self._on_slider)
        self.frameSpin.valueChanged.connect(self._on_slider)
        self.fpsSpin.valueChanged.connect(self._on_fps)
        self.view.cursor_moved.connect(self.cursor_moved)
        for keys, slot in (
            ("Space", self.toggle_play),
            ("Left", lambda: self.go_to(self.frame - 1)),
            ("Right", lambda: self.go_to(self.frame + 1)),
            ("Home", lambda: self.go_to(0)),
            ("End", lambda: self.go_to(self.scan.n_frames - 1) if self.scan else None),
        ):
            shortcut = QShortcut(QKeySequence(keys), self)
            shortcut.setContext(Qt.WidgetWithChildrenShortcut)
            shortcut.activated.connect(slot)

    def _make_plots(self) -> None:
        self.plot.setBackground("w")
        self.x_plot = self.plot.addPlot(row=0, col=0)
        self.y_plot = self.plot.addPlot(row=1, col=0)
        self.y_plot.setXLink(self.x_plot)
        for item, name in ((self.x_plot, "x (column)"), (self.y_plot, "y (row)")):
            item.setLabel("left", name)
            item.showGrid(x=True, y=True, alpha=0.3)
            item.setMenuEnabled(False)
        self.y_plot.setLabel("bottom", "frame")
        self.y_plot.getViewBox().invertY(True)  # rows grow downwards, as in the image
        self.frame_lines = [pg.InfiniteLine(angle=90, pen=pg.mkPen((30, 30, 30), width=1)) for _ in range(2)]
        self.x_plot.addItem(self.frame_lines[0])
        self.y_plot.addItem(self.frame_lines[1])
        self.plot.scene().sigMouseClicked.connect(self._on_plot_click)

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if not self._sized:  # three fifths for the image, two for the position plots
            self._sized = True
            total = max(self.splitter.height(), 500)
            self.splitter.setSizes([total * 3 // 5, total - total * 3 // 5])

    # -----------------------------------------------------------------------------------------
    # Data

    def set_scan(self, scan: Scan) -> None:
        """Show ``scan`` (truth and detections that do not fit it are dropped)."""
        self.pause()
        self.scan = scan
        for name in ("truth", "detections"):
            points = getattr(self, name)
            if points is not None:
                try:
                    check_matches_scan(points, scan)
                except UtmrError:
                    setattr(self, name, None)
        self._updating = True
        for w in (self.frameSlider, self.frameSpin):
            w.setRange(0, scan.n_frames - 1)
        self._updating = False
        if scan.frame_rate_hz:
            self.fpsSpin.setValue(min(60.0, max(0.2, scan.frame_rate_hz)))
        self.frame = min(self.frame, scan.n_frames - 1)
        self.view.set_image(scan.display(self.frame), keep_view=False)
        self._rescore()

    def set_truth(self, points: PointsFile | None, path: str | Path | None = None) -> None:
        """Draw ``points`` (kind truth) as the truth; checked against the scan."""
        self._check(points, "truth", path)
        self.truth = points
        self.truth_path = Path(path) if path else None
        self._rescore()

    def set_detections(self, points: PointsFile | None, path: str | Path | None = None) -> None:
        """Draw ``points`` as detections, scored against the truth."""
        self._check(points, "detections", path)
        self.detections = points
        self.detections_path = Path(path) if path else None
        self._rescore()

    def _check(self, points: PointsFile | None, kind: str, path) -> None:
        if points is None:
            return
        if self.scan is None:
            raise UtmrError("open a scan before loading points")
        if kind == "truth" and points.kind != "truth":
            raise UtmrError(f"{path or 'points'}: kind is {points.kind!r}, not a truth file")
        check_matches_scan(points, self.scan, path)

    def load_truth(self, path: str | Path) -> None:
        self.set_truth(load_points(path), path)

    def load_detections(self, path: str | Path) -> None:
        self.set_detections(load_points(path), path)

    def _load_dialog(self, title: str, loader) -> None:
        path = dialogs.open_file(self, title, str(Path.cwd()), "utmr points (*.json);;All files (*)")
        if not path:
            return
        try:
            loader(path)
        except UtmrError as error:
            dialogs.error(self, title, str(error))

    def truth_dialog(self) -> None:
        self._load_dialog("Open a truth file", self.load_truth)

    def detections_dialog(self) -> None:
        self._load_dialog("Open a detections file", self.load_detections)

    def _rescore(self) -> None:
        if self.scan is None:
            return
        if self.truth is None and self.detections is None:
            self.marks = []
        else:
            self.marks = classify_frames(
                self.truth,
                self.detections,
                spacing_mm=self.scan.pixel_spacing_mm,
                cutoff_mm=self.cutoffSpin.value(),
                method=self.methodCombo.currentText(),
                n_frames=self.scan.n_frames,
            )
        names = [
            f"truth {self.truth_path.name if self.truth_path else ('(memory)' if self.truth else 'none')}",
            f"detections {self.detections_path.name if self.detections_path else ('(memory)' if self.detections else 'none')}",
        ]
        self.filesLabel.setText("; ".join(names) + self._summary())
        self._draw_plot()
        self._show_frame()

    def _summary(self) -> str:
        if self.truth is None or self.detections is None:
            return ""
        counts = {MATCHED: 0, MISSED: 0, FALSE: 0}
        for m in self.marks:
            for s in m.truth_status:
                if s in (MATCHED, MISSED):
                    counts[s] += 1
            counts[FALSE] += sum(s == FALSE for s in m.detection_status)
        skipped = sum(not m.labelled for m in self.marks)
        return (
            f": {counts[MATCHED]} matched, {counts[MISSED]} missed, {counts[FALSE]} false"
            f" ({skipped} unlabelled frame{'s' if skipped != 1 else ''} skipped)"
        )

    # -----------------------------------------------------------------------------------------
    # Drawing

    def _draw_plot(self) -> None:
        for item in (self.x_plot, self.y_plot):
            for child in list(item.items):
                if child not in self.frame_lines:
                    item.removeItem(child)
        if not self.marks:
            return
        for first, last in _runs([not m.labelled for m in self.marks]):
            for item in (self.x_plot, self.y_plot):
                region = pg.LinearRegionItem((first - 0.5, last + 0.5), movable=False,
                                             brush=pg.mkBrush(200, 200, 200, 90), pen=pg.mkPen(None))
                region.setZValue(-10)
                item.addItem(region)
        for which, symbol, size in (("truth", "o", 7), ("detection", "x", 9)):
            frames, xs, ys, brushes = [], [], [], []
            for i, m in enumerate(self.marks):
                xy = m.truth_xy if which == "truth" else m.detection_xy
                status = m.truth_status if which == "truth" else m.detection_status
                for (x, y), s in zip(xy, status):
                    frames.append(i)
                    xs.append(x)
                    ys.append(y)
                    brushes.append(pg.mkBrush(*COLORS[s]))
            if not frames:
                continue
            pens = [pg.mkPen(b.color().darker(150)) for b in brushes]
            for item, values in ((self.x_plot, xs), (self.y_plot, ys)):
                item.addItem(pg.ScatterPlotItem(x=frames, y=values, symbol=symbol, size=size, brush=brushes, pen=pens))

    def _show_frame(self) -> None:
        if self.scan is None:
            return
        i = self.frame
        self.view.set_image(self.scan.display(i))
        self.view.clear_layer("truth")
        self.view.clear_layer("detections")
        self.view.clear_layer("pairs")
        for line in self.frame_lines:
            line.setValue(i)
        self._updating = True
        self.frameSlider.setValue(i)
        self.frameSpin.setValue(i)
        self._updating = False
        source = self.scan.sources[i] if i < len(self.scan.sources) else ""
        if not self.marks:
            self.frameInfoLabel.setText(f"Frame {i} ({source}): load a truth or detections file")
            return
        m = self.marks[i]
        for a, b in m.pairs:
            self.view.add_polyline([m.truth_xy[a], m.detection_xy[b]], layer="pairs", color=COLORS[MATCHED], width_px=1.0)
        if len(m.truth_xy):
            self.view.add_points(m.truth_xy, layer="truth", color=[COLORS[s] for s in m.truth_status],
                                 shape="circle", size_px=16, width_px=2.0, dashed=not m.labelled)
        if len(m.detection_xy):
            shapes = {s: ("plus" if s in (MATCHED, DETECTION) else "cross") for s in set(m.detection_status)}
            for s, shape in shapes.items():
                idx = [j for j, st in enumerate(m.detection_status) if st == s]
                self.view.add_points(m.detection_xy[idx], layer="detections", color=COLORS[s], shape=shape,
                                     size_px=11, width_px=2.0, z=11)
        if not m.labelled:
            text = "truth: not labelled (not scored)"
        elif self.truth is not None and self.detections is not None:
            text = (f"{len(m.truth_xy)} truth, {len(m.detection_xy)} detections: {m.truth_status.count(MATCHED)} "
                    f"matched, {m.truth_status.count(MISSED)} missed, {m.detection_status.count(FALSE)} false")
        else:
            text = f"{len(m.truth_xy) or len(m.detection_xy)} point(s)"
        self.frameInfoLabel.setText(f"Frame {i} ({source}): {text}")

    # -----------------------------------------------------------------------------------------
    # Playback

    def go_to(self, frame: int) -> None:
        if self.scan is None:
            return
        frame = max(0, min(int(frame), self.scan.n_frames - 1))
        if frame != self.frame:
            self.frame = frame
            self._show_frame()
            self.frame_changed.emit(frame)

    def _on_slider(self, value: int) -> None:
        if not self._updating:
            self.go_to(value)

    def _on_plot_click(self, event) -> None:
        pos = event.scenePos()
        for item in (self.x_plot, self.y_plot):
            if item.sceneBoundingRect().contains(pos):
                self.go_to(int(round(item.getViewBox().mapSceneToView(pos).x())))
                return

    def _on_fps(self, fps: float) -> None:
        self.timer.setInterval(int(round(1000.0 / max(fps, 0.2))))

    def is_playing(self) -> bool:
        return self.timer.isActive()

    def play(self) -> None:
        if self.scan is None:
            return
        self._on_fps(self.fpsSpin.value())
        self.timer.start()
        self.playButton.setText("Pause")

    def pause(self) -> None:
        self.timer.stop()
        self.playButton.setText("Play")

    def toggle_play(self) -> None:
        if self.is_playing():
            self.pause()
        else:
            self.play()

    def _tick(self) -> None:
        if self.scan is None:
            self.pause()
            return
        if self.frame + 1 < self.scan.n_frames:
            self.go_to(self.frame + 1)
        elif self.loopCheck.isChecked():
            self.go_to(0)
        else:
            self.pause()

    # -----------------------------------------------------------------------------------------
    # Page protocol

    def image_views(self) -> list:
        return [self.view]

    def can_close(self) -> bool:
        return True

    def shutdown(self) -> None:
        self.pause()
