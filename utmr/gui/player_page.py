"""The player and processing page: play a scan, tune the chain, see every intermediate.

Layout from ``qt_ui/player_page.ui``. The page wires widgets to the Qt-free logic:
:class:`~utmr.gui.playback.Playback` (the clock), :class:`~utmr.pipeline.chain.Chain` (run by
:class:`~utmr.gui.workers.LiveChain` in a worker, latest request wins, late results refused by a
:class:`~utmr.gui.latest.ResultGate`), :class:`~utmr.gui.parameter_panel.ParameterPanel`
(generated from the schema), :mod:`utmr.gui.overlay` (what the final view draws and states),
:class:`~utmr.gui.live_score.LiveScorePanel` (the score against a truth file, while tuning),
:mod:`utmr.gui.presets` (presets with their templates) and
:func:`~utmr.pipeline.chain.detect_scan` / :func:`~utmr.points.save_points` for whole-scan runs.

Left view: the original frame. Right view: the chosen intermediate (the final overlay is drawn
as vector items in image coordinates, so it stays sharp at any zoom). Both views zoom and pan
together. A click sets the flood-fill seed; in template mode a dragged box cuts a template.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from PyQt5 import uic
from PyQt5.QtCore import QPointF, Qt, QTimer, pyqtSignal
from PyQt5.QtGui import QBrush, QColor, QFont, QKeySequence, QPen, QTransform
from PyQt5.QtWidgets import QGraphicsItem, QGraphicsRectItem, QGraphicsSimpleTextItem, QShortcut, QWidget

from utmr.atomic import atomic_write_bytes
from utmr.convert import write_video
from utmr.errors import UtmrError
from utmr.gui import dialogs
from utmr.gui.image_view import ImageView
from utmr.gui.latest import ChainReply, ChainRequest, ResultGate
from utmr.gui.live_score import LiveScorePanel, draw_point_status, result_points
from utmr.gui.overlay import (
    colour_runs,
    export_frame,
    measurements,
    reason_summary,
    reasons_for,
    stage_label,
    timing_rows,
    wire_segments,
)
from utmr.gui.parameter_panel import ParameterPanel
from utmr.gui.playback import SPEEDS, Playback
from utmr.gui.presets import choose_preset, misfit, save_preset_with_templates, store_template, template_size
from utmr.gui.session import Session
from utmr.gui.settings import Settings
from utmr.gui.workers import LiveChain, Task
from utmr.pipeline.chain import Cancelled, Chain, detect_scan
from utmr.pipeline.history import TrackHistory
from utmr.pipeline.markers import cut_template
from utmr.pipeline.params import Params, PresetError, load_preset
from utmr.pipeline.result import IMAGE_NAMES, FrameResult
from utmr.pipeline.risk import BOX_RGB, MARKER_RGB, MIN_RGB
from utmr.pipeline.schema import SCHEMA, STAGE_NAMES
from utmr.pipeline.slicing import log_histogram
from utmr.points import save_points
from utmr.resources import PRESETS_DIR, ui_path
from utmr.scan import Scan

MAX_TICK_MS = 20
FPS_REFRESH_S = 0.25
SEED_RGB = (255, 0, 255)
WINDOW_RGB = (80, 160, 255)
WINDOW_IMAGES = ("spectrum", "filtered", "edges", "morphology")
"""Images computed only in the search window (``FrameResult.window``) when there is one (the
spectrum is the filtered image's, 0 outside the window)."""
FREQUENCY_IMAGES = ("spectrum",)
"""Images in frequency space: no marks in image coordinates (seed, markers, score) on them."""
DEFAULT_STAGE = "overlay"
TRACKED_STAGES = STAGE_NAMES[: STAGE_NAMES.index("wire") + 1]
"""The stages whose parameters a frame's tracking prior depends on (the wire stage picks the
markers a track keeps)."""
MAX_TRACKS = 64
"""The player keeps the tracks of at most this many frames (the latest run), each holding up to
``motion.frames`` frames."""


def _param_of_kind(kind: str):
    """The first schema parameter of ``kind`` (the seed is the ``point``, templates the
    ``templates`` parameter)."""
    return next(p for stage in SCHEMA for p in stage.params if p.kind == kind)


class ChainRunner:
    """Runs requests on one :class:`Chain` (in the worker thread only; it keeps the cache).

    Each frame's tracking prior is the track of the last run of the frame before it on the same
    scan with the same detection parameters (the stages up to the wire stage). A frame without
    one (after a jump, or a change to those parameters) has the frames before it run first when
    the request gives them (:class:`~utmr.pipeline.history.TrackHistory`; the page does while
    paused), so it shows what ``utmr detect`` gives, or nearly."""

    def __init__(self) -> None:
        self.chain = Chain()
        self.history = TrackHistory(self.chain, max_tracks=MAX_TRACKS)
        self._tracks_for: tuple | None = None

    def __call__(self, request: ChainRequest) -> FrameResult:
        detection = (request.scan_key,) + tuple(request.params.stage_key(name) for name in TRACKED_STAGES)
        if self._tracks_for != detection:
            self.history.clear()
            self._tracks_for = detection

        def frame_of(index: int) -> np.ndarray:
            return request.image if index == request.frame else request.frames(index)

        result = self.history.run(frame_of, request.frame, spacing_mm=request.spacing_mm, params=request.params,
                                  reach=None if request.frames is not None else 0)
        for name in request.prepare:
            result.images[name]
        return result


def link_views(a: ImageView, b: ImageView) -> None:
    """Make two views zoom and scroll together. A fitted view fits itself on resize, so only a
    zoom chosen by the user is copied; a guard stops the two views echoing each other."""
    echoing = [False]

    def follow(source: ImageView, target: ImageView) -> None:
        def zoom(factor: float) -> None:
            if echoing[0] or source.is_fitted():
                return
            echoing[0] = True
            try:
                target.set_zoom(factor)
                target.horizontalScrollBar().setValue(source.horizontalScrollBar().value())
                target.verticalScrollBar().setValue(source.verticalScrollBar().value())
            finally:
                echoing[0] = False

        def scroll(bar_of_target, value: int) -> None:
            if not echoing[0] and not source.is_fitted():
                echoing[0] = True
                try:
                    bar_of_target().setValue(value)
                finally:
                    echoing[0] = False

        source.zoom_changed.connect(zoom)
        source.horizontalScrollBar().valueChanged.connect(lambda v: scroll(target.horizontalScrollBar, v))
        source.verticalScrollBar().valueChanged.connect(lambda v: scroll(target.verticalScrollBar, v))

    follow(a, b)
    follow(b, a)


class PlayerPage(QWidget):
    """Player, processed views, parameter panel, presets and whole-scan runs."""

    stage_changed = pyqtSignal(str)
    rendered = pyqtSignal(int)
    """Emitted with the frame index each time a processed result is drawn."""

    def __init__(self, session: Session, settings: Settings, parent: QWidget | None = None):
        super().__init__(parent)
        uic.loadUi(str(ui_path("player_page")), self)
        self.session = session
        self.settings = settings
        self.scan: Scan | None = None
        self.playback: Playback | None = None
        self.reply: ChainReply | None = None
        self.job: Task | None = None
        self.gate = ResultGate()
        self.live = LiveChain(ChainRunner(), self)
        self.live.reply.connect(self._on_reply)
        self._last_fps_update = 0.0
        self._seed_param = _param_of_kind("point")
        self._preset_why: str | None = None
        self._templates_param = _param_of_kind("templates")

        self.panel = ParameterPanel(session.params, self.paramHost)
        self.paramHostLayout.addWidget(self.panel)
        self.panel.params_edited.connect(self.session.set_params)
        self.live_score = LiveScorePanel(settings, self.sideArea)
        self.sideLayout.addWidget(self.live_score)
        self.live_score.statuses_changed.connect(lambda _status: self._draw_score_marks())
        self.live_score.params_changed(session.params)
        self.session.params_changed.connect(self._params_changed)
        self.session.preset_changed.connect(self._preset_changed)
        self.session.scan_changed.connect(self.set_scan)

        for name in IMAGE_NAMES:
            self.stageCombo.addItem(stage_label(name), name)
        self.stageCombo.setCurrentIndex(IMAGE_NAMES.index(DEFAULT_STAGE))
        self.stageCombo.currentIndexChanged.connect(self._stage_index_changed)
        for speed in SPEEDS:
            self.speedCombo.addItem(f"{speed:g}x", speed)
        self.speedCombo.setCurrentIndex(SPEEDS.index(1.0))

        self.timer = QTimer(self)
        self.timer.setTimerType(Qt.PreciseTimer)
        self.timer.timeout.connect(self._tick)

        self._setup_views()
        self._connect_controls()
        self._setup_shortcuts()
        self.mainSplitter.setStretchFactor(0, 3)
        self.mainSplitter.setStretchFactor(1, 1)
        self.plotView.setVisible(False)
        self.jobProgress.setTextVisible(False)  # no "0%" while no job has run
        height = 6 * self.fontMetrics().lineSpacing() + 4  # fixed: the views do not jump
        self.resultScroll.setFixedHeight(height)  # a longer readout scrolls
        self.timingLabel.setFixedHeight(height)
        self.timingLabel.setAlignment(Qt.AlignLeft | Qt.AlignTop)
        self._preset_changed()
        self._update_controls()

    # -- set-up --------------------------------------------------------------------------------

    def _setup_views(self) -> None:
        link_views(self.originalView, self.processedView)
        plot = self.plotView
        plot.setBackground("w")
        plot.setMouseEnabled(x=False, y=False)
        plot.hideButtons()
        plot.getPlotItem().setMenuEnabled(False)
        for axis in ("bottom", "left"):  # no SI prefix: "cycles/px" would read in milli-units
            plot.getAxis(axis).enableAutoSIPrefix(False)
        for view in self.image_views():
            view.clicked.connect(self._view_clicked)
            view.box_dragged.connect(self._box_dragged)
            view.cursor_moved.connect(self.session.set_cursor)
            view.cursor_left.connect(lambda: self.session.set_cursor(None, None))

    def _connect_controls(self) -> None:
        self.playButton.clicked.connect(self.toggle_play)
        self.firstButton.clicked.connect(lambda: self.seek(0))
        self.lastButton.clicked.connect(lambda: self.seek(self.scan.n_frames - 1 if self.scan else 0))
        self.backButton.clicked.connect(lambda: self.step(-1))
        self.forwardButton.clicked.connect(lambda: self.step(1))
        self.seekSlider.valueChanged.connect(self._slider_moved)
        self.speedCombo.currentIndexChanged.connect(self._speed_chosen)
        self.baseFpsSpin.valueChanged.connect(self._base_fps_changed)
        self.loopCheck.toggled.connect(self._loop_toggled)
        self.scannerCheck.toggled.connect(self._scanner_toggled)
        self.everyFrameCheck.toggled.connect(self._every_frame_toggled)
        self.processCheck.toggled.connect(lambda _on: self.request_current())
        self.autoSeedButton.clicked.connect(self.auto_seed)
        self.templateModeButton.toggled.connect(self.set_template_mode)
        self.runScanButton.clicked.connect(self.detect_all)
        self.exportButton.clicked.connect(self.export_video)
        self.cancelJobButton.clicked.connect(self.cancel_job)
        self.loadPresetButton.clicked.connect(self.load_preset_dialog)
        self.savePresetButton.clicked.connect(self.save_preset)
        self.saveAsPresetButton.clicked.connect(self.save_preset_as)
        self.revertPresetButton.clicked.connect(self.revert_preset)

    def _setup_shortcuts(self) -> None:
        """Player keys work while the views or the transport bar have the focus; the job keys
        anywhere on the page."""
        viewer = [
            ("Space", self.toggle_play), ("Left", lambda: self.step(-1)), ("Right", lambda: self.step(1)),
            ("Shift+Left", lambda: self.step(-10)), ("Shift+Right", lambda: self.step(10)),
            ("Home", lambda: self.seek(0)), ("End", lambda: self.seek(self.scan.n_frames - 1 if self.scan else 0)),
            ("[", self.slower), ("]", self.faster), ("L", self.loopCheck.toggle), ("S", self.scannerCheck.toggle),
            ("E", self.everyFrameCheck.toggle), ("T", self.templateModeButton.toggle), ("A", self.auto_seed),
        ]
        self.shortcuts: dict[str, QShortcut] = {}
        for keys, slot in viewer:
            shortcut = QShortcut(QKeySequence(keys), self.viewerArea)
            shortcut.setContext(Qt.WidgetWithChildrenShortcut)
            shortcut.activated.connect(slot)
            self.shortcuts[keys] = shortcut
        for keys, slot in (("Ctrl+R", self.detect_all), ("Ctrl+E", self.export_video)):
            shortcut = QShortcut(QKeySequence(keys), self)
            shortcut.setContext(Qt.WidgetWithChildrenShortcut)
            shortcut.activated.connect(slot)
            self.shortcuts[keys] = shortcut

    # -- page protocol -------------------------------------------------------------------------

    def image_views(self) -> list[ImageView]:
        return [self.originalView, self.processedView]

    def stage_names(self) -> list[tuple[str, str]]:
        """``(image name, label)`` of every intermediate the processed view can show."""
        return [(name, stage_label(name)) for name in IMAGE_NAMES]

    def stage(self) -> str:
        return self.stageCombo.currentData()

    def set_stage(self, name: str) -> None:
        self.stageCombo.setCurrentIndex(IMAGE_NAMES.index(name))

    def _stage_index_changed(self, _index: int) -> None:
        self.stage_changed.emit(self.stage())
        self.request_current()

    def next_stage(self, delta: int) -> None:
        self.stageCombo.setCurrentIndex((self.stageCombo.currentIndex() + delta) % self.stageCombo.count())

    def activated(self) -> None:
        """The page came to the front: the status bar shows its frame."""
        if self.scan is not None:
            self.session.set_frame(self.current_frame())

    def can_close(self) -> bool:
        """Before the window closes: offer to save changed parameters, stop a running job."""
        if not self._settle_unsaved("quitting"):
            return False
        if self.job is not None:
            if not dialogs.confirm(self, "A job is running", "Detection or export is running. Cancel it and quit?"):
                return False
        return True

    def shutdown(self) -> None:
        self.timer.stop()
        self.live_score.shutdown()
        if self.job is not None:
            self.job.cancel()
            self.job.wait()
        self.live.stop()

    # -- scan and frames -----------------------------------------------------------------------

    def set_scan(self, scan: Scan) -> None:
        """Show ``scan`` from its first frame (paused)."""
        self.timer.stop()
        self.gate.invalidate()
        self.scan = scan
        self.reply = None
        self.playback = Playback(
            scan.n_frames, scan.frame_times_s, base_fps=self.baseFpsSpin.value(),
            speed=self.speedCombo.currentData(), loop=self.loopCheck.isChecked(),
            mode="fixed", every_frame=self.everyFrameCheck.isChecked(),
        )
        available = self.playback.scanner_available
        self.scannerCheck.setEnabled(available)
        interval = scan.frame_interval_s
        self.scannerCheck.setToolTip(
            (f"Scanner mode: play at the scan's own frame interval ({interval:.3g} s, from the acquisition "
             "times) (S)") if available else "Scanner mode needs acquisition times; this scan has none")
        if available and self.scannerCheck.isChecked():  # the box keeps the user's choice for the next scan
            self.playback.set_mode("scanner", time.monotonic())
        self.baseFpsSpin.setEnabled(not (available and self.scannerCheck.isChecked()))
        with _blocked(self.seekSlider):
            self.seekSlider.setRange(0, scan.n_frames - 1)
            self.seekSlider.setValue(0)
        for view in self.image_views():
            view.clear_overlays()
        self.live_score.set_scan(scan, self.session.truth, self.session.truth_label)
        self._preset_changed()
        self.show_frame(0)
        for view in self.image_views():
            view.fit_to_window()
        self._update_controls()

    def show_frame(self, index: int) -> None:
        """Draw frame ``index`` in the original view and ask the chain for the processed one."""
        if self.scan is None:
            return
        image = self.scan.display(index)
        self.originalView.set_image(image)
        self.session.set_frame(index)
        with _blocked(self.seekSlider):
            self.seekSlider.setValue(index)
        t = self.scan.frame_times_s[index]
        when = f"{t:.2f} s" if np.isfinite(t) else "no time"
        self.frameLabel.setText(f"frame {index + 1}/{self.scan.n_frames}  {when}")
        self.originalTitle.setText(f"Original - frame {index + 1}")
        if self.processCheck.isChecked():
            self._request(index, image)
        else:
            self.processedView.set_image(image)
            self.processedTitle.setText("Processed - the chain is off (Run the chain)")
            self.processedView.clear_overlays()
            self.playback.presented(index, time.monotonic())

    def current_frame(self) -> int:
        return self.playback.index if self.playback is not None else 0

    def request_current(self) -> None:
        """Process the current frame again (after a change of parameters or of the view)."""
        if self.scan is not None:
            self.show_frame(self.current_frame())

    def _request(self, index: int, image: np.ndarray) -> None:
        stage = self.stage()
        prepare = tuple(dict.fromkeys((stage, "input", "second_pass")))
        self.live.submit(ChainRequest(self.gate.issue(), self.session.scan_key, index, image,
                                      self.scan.pixel_spacing_mm, self.session.params, prepare,
                                      frames=self.prior_source()))

    def prior_source(self):
        """What a request may use to build its frame's missing prior: the scan's frames while
        paused (a seek, a step or a parameter change shows what ``utmr detect`` gives, or
        nearly); nothing while playing, so frames the latest-wins queue skips are not run after
        all (frames played in order have their prior anyway)."""
        if self.playback is not None and self.playback.playing:
            return None
        return self.scan.display

    def _on_reply(self, reply: ChainReply) -> None:
        if reply.request.scan_key != self.session.scan_key or not self.gate.accept(reply.request.seq):
            return
        self.reply = reply
        self.render_processed()
        if reply.result is not None:
            self.live_score.frame_result(reply.request.frame, result_points(reply.result))
        if self.playback is not None:
            self.playback.presented(reply.request.frame, time.monotonic())
            self._schedule()
        self.rendered.emit(reply.request.frame)

    # -- drawing the processed view ------------------------------------------------------------

    def render_processed(self) -> None:
        """Draw the last accepted result in the processed view, with its readouts and the live
        score's marks (correct, missed, incorrect) when they are for this frame."""
        reply = self.reply
        view = self.processedView
        view.clear_overlays()
        self.originalView.clear_layer("seed")
        if reply is None:
            return
        frame = reply.request.frame
        if reply.error is not None:
            view.set_image(reply.request.image)
            self.processedTitle.setText(f"Processed - frame {frame + 1}: the chain failed")
            self.resultLabel.setText(f"<span style='color:#d04040'>chain failed: {reply.error}</span>")
            self.timingLabel.setText("")
            return
        result: FrameResult = reply.result
        name = self.stage()
        image = result.images[name] if name != "overlay" else result.images["input"]
        why = reasons_for(result, name)
        if image is None:
            image = np.zeros_like(reply.request.image)
        view.set_image(image)
        title = f"{stage_label(name)} - frame {frame + 1}"
        if name in WINDOW_IMAGES and result.window is not None:
            why = why + ["in the search window around the previous frames' vessel"]
            if name != "spectrum":  # a box in image coordinates
                x0, y0, x1, y1 = result.window
                view.add_boxes([[x0 - 0.5, y0 - 0.5, x1 - 0.5, y1 - 0.5]], layer="window", color=WINDOW_RGB,
                               width_px=1.0, dashed=True)
        self.processedTitle.setText(title + (f"  ({'; '.join(why)})" if why and name != "overlay" else ""))
        if name == "overlay":
            self._draw_final(result)
        self._draw_seed(result, name not in FREQUENCY_IMAGES)
        self._draw_score_marks()
        self._draw_plot(result, name)
        self._show_readouts(result, reply)

    def _draw_score_marks(self) -> None:
        """The live score's marks of the frame shown (none if the score is for another frame
        or there is no truth)."""
        status = self.live_score.point_status
        reply = self.reply
        shown = (status is not None and reply is not None and reply.result is not None
                 and status.frame == reply.request.frame and self.stage() not in FREQUENCY_IMAGES)
        draw_point_status(self.processedView, status if shown else None)

    def _draw_final(self, result: FrameResult) -> None:
        view = self.processedView
        m = measurements(result)
        segments = wire_segments(result)
        if segments is not None:
            for points, rgb in colour_runs(*segments):
                view.add_polyline(points, layer="wire", color=rgb, width_px=3.0)
        markers = result.wire.markers_xy if result.wire is not None else result.markers.xy
        if len(markers):
            view.add_points(markers, layer="markers", color=MARKER_RGB, shape="circle", size_px=11, width_px=1.5)
        if m.tip_xy is not None:
            view.add_points([m.tip_xy], layer="markers", color=(255, 255, 255), shape="circle", size_px=6,
                            filled=True, width_px=1.0)
        if result.tip_angle is not None:
            x0, y0, x1, y1 = result.tip_angle.box
            view.add_boxes([[x0, y0, x1, y1]], layer="tip", color=BOX_RGB, width_px=1.5)
            if m.tip_angle_deg is not None:
                self._add_text(f"tip {m.tip_angle_deg:.1f} deg", (x1, y0), BOX_RGB, "tip")
        if m.min_xy is not None and m.min_distance_mm is not None:
            if m.wall_xy is not None:
                view.add_polyline([m.min_xy, m.wall_xy], layer="min", color=MIN_RGB, width_px=2.0)
            view.add_points([m.min_xy], layer="min", color=MIN_RGB, shape="circle", size_px=14, width_px=2.0)
            self._add_text(f"{m.min_distance_mm:.2f} mm", m.min_xy, MIN_RGB, "min")

    def _add_text(self, text: str, xy, color, layer: str) -> None:
        """A readout beside image point ``xy``, in ``color`` on a dark plate so that it stays
        readable on bright tissue and above the other marks."""
        label = QGraphicsSimpleTextItem(text)
        font = QFont()
        font.setPointSize(10)
        font.setBold(True)
        label.setFont(font)
        label.setBrush(QBrush(QColor(*color)))
        plate = QGraphicsRectItem(label.boundingRect().adjusted(-3.0, -1.0, 3.0, 1.0))
        plate.setBrush(QBrush(QColor(0, 0, 0, 170)))
        plate.setPen(QPen(Qt.NoPen))
        label.setParentItem(plate)
        plate.setFlag(QGraphicsItem.ItemIgnoresTransformations, True)
        plate.setPos(QPointF(float(xy[0]), float(xy[1])))
        plate.setTransform(QTransform.fromTranslate(9.0, -20.0))
        plate.setZValue(50)
        self.processedView.add_item(plate, layer)

    def _draw_seed(self, result: FrameResult, on_processed: bool) -> None:
        """The seed on the original view, and on the processed one if ``on_processed``."""
        if result.seed_xy is None:
            return
        dashed = result.seed_source == "auto"
        for view in self.image_views() if on_processed else [self.originalView]:
            view.add_points([result.seed_xy], layer="seed", color=SEED_RGB, shape="plus", size_px=12,
                            width_px=2.0, dashed=dashed)

    def _draw_plot(self, result: FrameResult, name: str) -> None:
        plot = self.plotView
        plot.clear()
        if name == "sliced":
            levels = np.arange(257)
            plot.plot(levels, log_histogram(result.images["input"]), stepMode="center", pen=(150, 150, 150),
                      name="input")
            plot.plot(levels, log_histogram(result.images["sliced"]), stepMode="center", pen=(30, 90, 220),
                      name="sliced")
            plot.setLabel("bottom", "gray level (grey: input, blue: sliced)")
            plot.setLabel("left", "log(1+n)")
            plot.setVisible(True)
        elif name == "spectrum" and result.filter_response is not None:
            response = np.asarray(result.filter_response)
            rows, cols = response.shape
            plot.plot(np.fft.fftshift(np.fft.fftfreq(cols)), response[rows // 2], pen=(30, 90, 220))
            plot.plot(np.fft.fftshift(np.fft.fftfreq(rows)), response[:, cols // 2], pen=(220, 90, 30))
            plot.setLabel("bottom", "cycles/px (blue: along x, orange: along y)")
            plot.setLabel("left", "response")
            plot.setVisible(True)
        else:
            plot.setVisible(False)

    def _show_readouts(self, result: FrameResult, reply: ChainReply) -> None:
        lines = measurements(result).lines()
        seed = ("seed " + (f"({result.seed_xy[0]:.1f}, {result.seed_xy[1]:.1f}) {result.seed_source}"
                           if result.seed_xy is not None else "none"))
        why = reason_summary(result.reasons)
        html = "<b>" + "<br>".join(lines) + "</b><br>" + seed
        if why:
            html += f"<br><span style='color:#b06000'>{why}</span>"
        self.resultLabel.setText(html)
        self.resultLabel.setToolTip(why)
        cells = [f"{stage} {text}".replace(" ", "&nbsp;") for stage, text in timing_rows(result)]
        self.timingLabel.setText("<small>" + " &nbsp; ".join(cells)
                                 + f"<br>round trip {reply.seconds * 1000:.1f} ms</small>")

    # -- transport -----------------------------------------------------------------------------

    def toggle_play(self) -> None:
        if self.playback is None:
            return
        now = time.monotonic()
        if self.playback.toggle(now):
            self._schedule()
        else:
            self.timer.stop()
        self._update_controls()

    def play(self) -> None:
        if self.playback is not None and not self.playback.playing:
            self.toggle_play()

    def pause(self) -> None:
        if self.playback is not None and self.playback.playing:
            self.toggle_play()

    def seek(self, index: int) -> None:
        if self.playback is not None:
            self.show_frame(self.playback.seek(index, time.monotonic()))

    def step(self, delta: int) -> None:
        if self.playback is not None:
            self.timer.stop()
            self.show_frame(self.playback.step(delta, time.monotonic()))
            self._update_controls()

    def faster(self) -> None:
        """The next speed up (stays at 8x)."""
        if self.playback is not None:
            self.speedCombo.setCurrentIndex(SPEEDS.index(self.playback.faster(time.monotonic())))

    def slower(self) -> None:
        """The next speed down (stays at 0.25x)."""
        if self.playback is not None:
            self.speedCombo.setCurrentIndex(SPEEDS.index(self.playback.slower(time.monotonic())))

    def _speed_chosen(self, _index: int) -> None:
        if self.playback is not None:
            self.playback.set_speed(self.speedCombo.currentData(), time.monotonic())

    def _base_fps_changed(self, fps: float) -> None:
        if self.playback is not None:
            self.playback.set_base_fps(fps, time.monotonic())

    def _loop_toggled(self, on: bool) -> None:
        if self.playback is not None:
            self.playback.loop = on

    def _scanner_toggled(self, on: bool) -> None:
        if self.playback is not None:
            self.playback.set_mode("scanner" if on and self.playback.scanner_available else "fixed",
                                   time.monotonic())
        self.baseFpsSpin.setEnabled(not (on and self.scannerCheck.isEnabled()))

    def _every_frame_toggled(self, on: bool) -> None:
        if self.playback is not None:
            self.playback.every_frame = on

    def _slider_moved(self, value: int) -> None:
        self.seek(value)

    def _tick(self) -> None:
        playback = self.playback
        if playback is None:
            return
        now = time.monotonic()
        index = playback.tick(now)
        if index is not None:
            self.show_frame(index)
        if not playback.playing:
            self.timer.stop()
            self._update_controls()
            return
        self._schedule()
        if now - self._last_fps_update >= FPS_REFRESH_S:
            self._last_fps_update = now
            fps = playback.achieved_fps(now)
            self.fpsLabel.setText("- fps" if fps is None else f"{fps:.1f} fps")

    def _schedule(self) -> None:
        """Come back when the next frame is due (or, while a frame is awaited in "show every
        frame" mode, at the latest after :data:`MAX_TICK_MS`; its arrival ticks at once)."""
        playback = self.playback
        if playback is None or not playback.playing:
            return
        if playback.awaiting_presentation:
            self.timer.start(MAX_TICK_MS)
            return
        due = playback.next_due(time.monotonic())
        self.timer.start(int(min(max(due * 1000.0, 1.0), MAX_TICK_MS)))

    def _update_controls(self) -> None:
        has_scan = self.scan is not None
        playing = self.playback is not None and self.playback.playing
        self.playButton.setText("Pause" if playing else "Play")
        for widget in (self.playButton, self.firstButton, self.backButton, self.forwardButton, self.lastButton,
                       self.seekSlider, self.runScanButton, self.exportButton):
            widget.setEnabled(has_scan)
        if self.job is not None:
            self.runScanButton.setEnabled(False)
            self.exportButton.setEnabled(False)

    # -- seed and templates --------------------------------------------------------------------

    def _view_clicked(self, x: float, y: float, button: int, _modifiers: int) -> None:
        if button != int(Qt.LeftButton) or self.scan is None:
            return
        width, height = self.scan.image_size
        if not (-0.5 <= x < width - 0.5 and -0.5 <= y < height - 0.5):
            return
        self.set_seed(max(x, 0.0), max(y, 0.0))

    def set_seed(self, x: float, y: float) -> None:
        """Use image point ``(x, y)`` as the flood-fill seed."""
        if self.panel.set_value(self._seed_param.path, (round(x, 1), round(y, 1))):
            self.session.say(f"Flood-fill seed at x {x:.1f}, y {y:.1f}")

    def auto_seed(self) -> None:
        """Forget the clicked seed: the chain finds one."""
        self.panel.set_value(self._seed_param.path, None)

    def set_template_mode(self, on: bool) -> None:
        for view in self.image_views():
            view.set_box_mode(on)
        with _blocked(self.templateModeButton):
            self.templateModeButton.setChecked(on)
        if on:
            self.session.say("Template mode: drag a box around a marker void")

    def _box_dragged(self, x0: float, y0: float, x1: float, y1: float) -> None:
        if self.templateModeButton.isChecked():
            self.cut_template_box(x0, y0, x1, y1)

    def cut_template_box(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        """Cut a template centred in the box from the image the matcher searches (the second
        pass of the current frame) and add it to the parameters; False if refused."""
        if self.scan is None:
            return False
        param = self._templates_param
        refs = tuple(self.session.params.get(param.path))
        if param.maximum is not None and len(refs) >= param.maximum:
            self.session.say(f"Already {len(refs)} templates (at most {int(param.maximum)}); delete one first")
            return False
        reply = self.reply
        current = reply is not None and reply.result is not None and reply.request.frame == self.current_frame() \
            and reply.request.scan_key == self.session.scan_key
        source = reply.result.images["second_pass"] if current else self.scan.display(self.current_frame())
        center = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        size = template_size(x0, y0, x1, y1)
        try:
            template = cut_template(source, center, size)
        except ValueError as refusal:
            self.session.say(f"No template cut: {refusal}")
            return False
        ref = store_template(template, center, size)
        if self.panel.set_value(param.path, refs + (ref,)):
            self.session.say(f"Template {len(refs) + 1}: {size} px at x {center[0]:.1f}, y {center[1]:.1f}")
            return True
        return False

    # -- parameters and presets ----------------------------------------------------------------

    def _params_changed(self, params: Params) -> None:
        if self.panel.params != params:
            self.panel.set_params(params)
        self._preset_changed()
        self.live_score.params_changed(params)
        self.request_current()

    def _preset_changed(self) -> None:
        """The preset label: the preset, why it was chosen for the scan (if it was) and, in red,
        why the parameters do not fit the scan shown (if they do not)."""
        path = self.session.preset_path
        where = f" ({path.name})" if path is not None else " (schema defaults)"
        text = f"Parameters: <b>{self.session.preset_title()}</b>{where}"
        if self._preset_why:
            text += f"<br><small style='color:#606060'>{self._preset_why}</small>"
        problem = self.preset_problem()
        if problem:
            text += f"<br><span style='color:#d04040'>Do not fit this scan: {problem}</span>"
        self.presetLabel.setText(text)
        self.presetLabel.setToolTip(str(path) if path else "the schema's default values")
        self.revertPresetButton.setEnabled(self.session.modified)

    def preset_problem(self) -> str | None:
        """Why the parameters do not fit the scan shown, or None."""
        if self.scan is None:
            return None
        return misfit(self.session.params, self.session.preset_path, self.scan.shape)

    def apply_preset(self, params: Params, path: Path | None, name: str, why: str | None = None) -> None:
        """Use ``params`` (loaded from ``path``) as the unmodified preset; ``why`` it was chosen
        for the scan, if it was."""
        self._preset_why = why
        self.session.load_params(params, path, name)
        self.panel.set_params(params)

    def preset_for_scan(self, scan: Scan) -> str:
        """Keep the parameters if they fit ``scan``, else use the shipped preset that fits (or
        the defaults), asking first about unsaved changes (:func:`choose_preset`); returns what
        was chosen and why."""
        session = self.session
        untouched = session.preset_path is None and not session.modified and session.params == Params.defaults()
        current = None if untouched else (session.params, session.preset_path, session.preset_title())
        choice = choose_preset(scan.shape, current)
        if choice.kept:
            return choice.why
        if not self._settle_unsaved(f"switching to the parameters {choice.name}, which fit this scan"):
            problem = misfit(session.params, session.preset_path, scan.shape)
            return f"kept the parameters {session.preset_title()} although {problem}"
        self.apply_preset(choice.params, choice.path, choice.name, choice.why)
        if choice.path is not None:
            self.settings.set_last_preset(choice.path)
        return choice.why

    def load_preset_file(self, path: str | Path) -> bool:
        """Load the preset at ``path``; False (with a message) if it is refused."""
        try:
            params = load_preset(path)
        except PresetError as refusal:
            dialogs.error(self, "Cannot load the preset", str(refusal))
            return False
        self.apply_preset(params, Path(path), Path(path).stem)
        self.settings.set_last_preset(path)
        self.settings.set_folder("preset", path)
        self.session.say(f"Loaded parameters from {path}")
        return True

    def load_preset_dialog(self) -> None:
        if not self._settle_unsaved("loading other parameters"):
            return
        path = dialogs.open_file(self, "Load parameters", self.settings.folder("preset"),
                                 "Presets (*.json);;All files (*)")
        if path:
            self.load_preset_file(path)

    def save_preset(self) -> bool:
        """Save to the preset file the parameters came from (Save as for built-in presets)."""
        path = self.session.preset_path
        if path is None or Path(path).resolve().parent == PRESETS_DIR.resolve():
            return self.save_preset_as()
        return self.save_preset_to(path)

    def save_preset_as(self) -> bool:
        start = str(Path(self.settings.folder("preset")) / f"{self.session.preset_name}.json")
        path = dialogs.save_file(self, "Save parameters as", start, "Presets (*.json)")
        return bool(path) and self.save_preset_to(path)

    def save_preset_to(self, path: str | Path) -> bool:
        """Write the parameters and their templates to ``path`` (replacing it: the caller asked)."""
        try:
            saved = save_preset_with_templates(self.session.params, path, force=True, name=Path(path).stem)
        except (UtmrError, OSError) as failure:
            dialogs.error(self, "Cannot save the preset", str(failure))
            return False
        self.session.mark_saved(saved, Path(path))
        self.panel.set_params(saved)
        self.settings.set_last_preset(path)
        self.settings.set_folder("preset", path)
        self.session.say(f"Saved parameters to {path}")
        return True

    def revert_preset(self) -> None:
        self.apply_preset(self.session.saved_params, self.session.preset_path, self.session.preset_name)

    def _settle_unsaved(self, doing: str) -> bool:
        """If the parameters changed since loading/saving, ask to save or discard; False to stop."""
        if not self.session.modified:
            return True
        answer = dialogs.save_discard_cancel(
            self, "Unsaved parameters",
            f"The parameters ({self.session.preset_title()}) have unsaved changes. Save them before {doing}?")
        if answer == dialogs.SAVE:
            return self.save_preset()
        return answer == dialogs.DISCARD

    # -- whole-scan jobs -----------------------------------------------------------------------

    def detect_all(self) -> None:
        """Ask for a file, run the chain over every frame in a worker and save the detections."""
        if self.scan is None or self.job is not None:
            return
        start = str(Path(self.settings.folder("detections")) / "detections.json")
        path = dialogs.save_file(self, "Save detections as", start, "Points files (*.json)")
        if path:
            self.detect_to(path)

    def detect_to(self, path: str | Path) -> Task:
        """Run the chain over the scan and write the detections to ``path`` (replacing it)."""
        scan, params, target = self.scan, self.session.params, Path(path)

        def job(progress, cancelled):
            points = detect_scan(scan, params, progress=progress, cancel=cancelled)
            save_points(points, target, force=True)
            return target

        self.settings.set_folder("detections", target)
        return self._start_job(Task(job, "detection", self), f"Detecting markers in {scan.n_frames} frames ...",
                               lambda saved: f"Saved detections of {scan.n_frames} frames to {saved}")

    def export_video(self) -> None:
        """Ask for a file and write the final overlay of every frame as an MP4."""
        if self.scan is None or self.job is not None:
            return
        start = str(Path(self.settings.folder("video")) / f"{self.scan.name.replace(':', '_')}_overlay.mp4")
        path = dialogs.save_file(self, "Export the overlay as MP4", start, "MP4 video (*.mp4)")
        if path:
            self.export_to(path)

    def export_to(self, path: str | Path) -> Task:
        """Write the overlay MP4 to ``path`` (replacing it), at the scan's own frame rate."""
        scan, params, target = self.scan, self.session.params, Path(path)
        fps = scan.frame_rate_hz or self.baseFpsSpin.value()

        def job(progress, cancelled):
            chain = Chain(params, cache=False)
            frames = []
            result = None
            for index in range(scan.n_frames):
                if cancelled():
                    raise Cancelled(f"export cancelled after {index} of {scan.n_frames} frames")
                result = chain.run(scan.display(index), spacing_mm=scan.pixel_spacing_mm, frame_index=index,
                                   previous=None if result is None else result.track)
                frames.append(export_frame(result))
                progress(index + 1, scan.n_frames + 1)
            with tempfile.TemporaryDirectory(prefix="utmr-video-") as folder:
                video = Path(folder) / "overlay.mp4"
                write_video(video, frames, fps)
                atomic_write_bytes(target, video.read_bytes())
            progress(scan.n_frames + 1, scan.n_frames + 1)
            return target

        self.settings.set_folder("video", target)
        return self._start_job(Task(job, "export", self), f"Exporting the overlay of {scan.n_frames} frames ...",
                               lambda saved: f"Wrote {saved} ({scan.n_frames} frames, {fps:.3g} fps)")

    def _start_job(self, task: Task, text: str, done_text) -> Task:
        self.job = task
        self.jobLabel.setText(text)
        self.jobProgress.setValue(0)
        self.jobProgress.setTextVisible(True)
        self.cancelJobButton.setEnabled(True)
        task.progress.connect(self._job_progress)
        task.succeeded.connect(lambda result: self.jobLabel.setText(done_text(result)))
        task.failed.connect(lambda message: (self.jobLabel.setText(message),
                                             dialogs.error(self, "The job failed", message)))
        task.cancelled.connect(lambda: (self.jobLabel.setText("Cancelled; nothing was written."),
                                        self.jobProgress.setValue(0), self.jobProgress.setTextVisible(False)))
        task.finished.connect(self._job_finished)
        self._update_controls()
        task.start()
        return task

    def _job_progress(self, done: int, total: int) -> None:
        self.jobProgress.setMaximum(max(total, 1))
        self.jobProgress.setValue(done)

    def _job_finished(self) -> None:
        task, self.job = self.job, None
        if task is not None:
            task.wait()
            task.deleteLater()
        self.cancelJobButton.setEnabled(False)
        self._update_controls()

    def cancel_job(self) -> None:
        if self.job is not None:
            self.job.cancel()
            self.jobLabel.setText("Cancelling ...")


class _blocked:
    """``with _blocked(widget):`` - no signals from ``widget`` inside the block."""

    def __init__(self, widget: QWidget):
        self._widget = widget

    def __enter__(self):
        self._old = self._widget.blockSignals(True)

    def __exit__(self, *exc):
        self._widget.blockSignals(self._old)
