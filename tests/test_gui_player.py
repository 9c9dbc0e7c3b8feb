"""The player and processing page in the real main window, offscreen, on the built-in phantom
(and the shared real series for a screenshot)."""

import functools
import re

import cv2
import numpy as np
import pytest
from PyQt5.QtCore import QEvent, QObject, QPoint, Qt

from utmr.compare import score_run
from utmr.gui import dialogs
from utmr.gui.app import PHANTOM_TRUTH_LABEL, phantom_preset
from utmr.gui.dialogs import save_file as real_save_file
from utmr.gui.live_score import STATUS_LAYER, percent_text
from utmr.gui.latest import ChainReply
from utmr.gui.main_window import MainWindow
from utmr.gui.overlay import reason_summary
from utmr.gui.settings import Settings
from utmr.phantom import generate_phantom
from utmr.pipeline import detect_scan
from utmr.pipeline.params import load_preset
from utmr.pipeline.result import IMAGE_NAMES
from utmr.points import check_matches_scan, load_points
from utmr.resources import preset_path
from utmr.scan import Scan

WAIT_MS = 10_000


@functools.lru_cache(maxsize=1)
def phantom():
    return generate_phantom("good_contrast")


@pytest.fixture
def window(qtbot, tmp_path, monkeypatch):
    def unexpected(*args, **kwargs):
        raise AssertionError(f"unexpected dialog: {args[1:3]}")

    for name in ("confirm", "save_discard_cancel", "error", "open_folder", "open_file", "save_file"):
        monkeypatch.setattr(dialogs, name, unexpected)
    win = MainWindow(settings=Settings.at_file(tmp_path / "settings.ini"))
    win.resize(1500, 950)
    win.show()
    qtbot.waitExposed(win)
    yield win
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)
    monkeypatch.setattr(dialogs, "confirm", lambda *a: True)
    assert win.close()
    win.deleteLater()


@pytest.fixture
def player(window, qtbot):
    page = window.page("player")
    page.apply_preset(*phantom_preset())  # as `utmr` starts
    with qtbot.waitSignal(page.rendered, timeout=WAIT_MS):
        window.session.set_scan(phantom().to_scan())
    window.show_page("player")
    assert page.playback.mode == "scanner"  # the default: the scan's own rate
    page.scannerCheck.setChecked(False)  # the tests play at a fixed, faster rate
    return page


@pytest.fixture
def scored_player(window, qtbot):
    """The player on the phantom with its own truth in the live score, the whole scan scored.
    The wire keeps only the largest chain of markers 40 mm apart, so some frames' detections are
    fewer than their grouped markers."""
    page = window.page("player")
    page.apply_preset(phantom_preset()[0].replace({"wire.max_gap_mm": 40.0}), None, "main chain")
    with qtbot.waitSignal(page.live_score.scan_score_changed, check_params_cb=lambda r: r is not None,
                          timeout=60_000):
        window.session.set_scan(phantom().to_scan(), phantom().truth_points(), PHANTOM_TRUTH_LABEL)
    settle(page, qtbot)
    return page


def settle(page, qtbot):
    """Wait until the live chain has answered every request and the answer is drawn."""
    qtbot.waitUntil(page.live.idle, timeout=WAIT_MS)
    qtbot.wait(20)


def view_point(view, x, y):
    return view.image_to_widget(x, y).toPoint()


def test_phantom_opens_with_the_final_overlay_and_its_own_truth(window, qtbot, screenshot_dir):
    player = window.page("player")
    with qtbot.waitSignal(player.live_score.scan_score_changed, check_params_cb=lambda r: r is not None,
                          timeout=60_000):
        window.open_phantom()  # as `utmr` starts: the phantom, its preset and its own truth
    settle(player, qtbot)
    result = player.reply.result
    live = player.live_score
    assert "phantom's own truth" in live.truthLabel.text() and "40/40 frames labelled" in live.truthLabel.text()
    assert live.frame_score is not None and live.frame_score.frame == 0
    assert live.frameRecall.text().endswith("%") and live.scanRecall.text().endswith("%")
    assert live.progressBar.text() == "40/40 frames scored"
    assert player.processedView.layer_items(STATUS_LAYER)
    assert player.stage() == "overlay"
    assert result.wire is not None, result.reasons
    view = player.processedView
    assert view.layer_items("wire") and view.layer_items("markers")
    assert view.image().shape == phantom().frames.shape[1:]
    assert "marker" in player.resultLabel.text() and "tip angle" in player.resultLabel.text()
    assert "total" in player.timingLabel.text()
    assert window.scanStatus.text() == f"scan: {phantom().name}"
    assert "1.25 x 1.25 mm" in window.spacingStatus.text()
    window.grab().save(str(screenshot_dir / "main_window_player.png"))


def test_play_pause_and_step_from_the_keyboard(player, qtbot):
    player.baseFpsSpin.setValue(40.0)
    player.originalView.setFocus()
    player.window().activateWindow()
    qtbot.keyClick(player.originalView, Qt.Key_Space)
    assert player.playback.playing and player.playButton.text() == "Pause"
    qtbot.waitUntil(lambda: player.current_frame() >= 3, timeout=WAIT_MS)
    qtbot.mouseClick(player.playButton, Qt.LeftButton)
    assert not player.playback.playing and player.playButton.text() == "Play"
    stopped = player.current_frame()
    qtbot.wait(150)
    assert player.current_frame() == stopped
    qtbot.keyClick(player.originalView, Qt.Key_Right)
    assert player.current_frame() == (stopped + 1) % phantom().n_frames
    qtbot.keyClick(player.originalView, Qt.Key_End)
    assert player.current_frame() == phantom().n_frames - 1
    qtbot.keyClick(player.originalView, Qt.Key_Home)
    assert player.current_frame() == 0
    qtbot.keyClick(player.originalView, Qt.Key_BracketRight)
    assert player.playback.speed == 2.0 and player.speedCombo.currentText() == "2x"
    qtbot.keyClick(player.originalView, Qt.Key_L)
    assert not player.playback.loop and not player.loopCheck.isChecked()
    qtbot.keyClick(player.originalView, Qt.Key_S)
    assert player.playback.mode == "scanner" and player.scannerCheck.isChecked()
    qtbot.keyClick(player.originalView, Qt.Key_E)
    assert player.playback.every_frame


def test_playing_shows_achieved_fps_and_every_frame_mode_skips_none(player, qtbot):
    player.everyFrameCheck.setChecked(True)
    player.baseFpsSpin.setValue(30.0)
    shown = []
    player.rendered.connect(shown.append)
    player.play()
    qtbot.waitUntil(lambda: len(shown) >= 8, timeout=WAIT_MS)
    player.pause()
    settle(player, qtbot)
    assert shown[:8] == list(range(1, 9))  # every frame, in order, none skipped
    assert player.fpsLabel.text().endswith("fps") and player.fpsLabel.text() != "- fps"


def test_seek_slider_shows_that_frame(player, window, qtbot):
    scan = window.session.scan
    with qtbot.waitSignal(player.rendered, timeout=WAIT_MS, check_params_cb=lambda frame: frame == 17):
        player.seekSlider.setValue(17)
    assert np.array_equal(player.originalView.image(), scan.display(17))
    assert window.session.frame == 17
    assert window.frameStatus.text().startswith("frame 18/40")
    assert player.reply.request.frame == 17


def test_changing_a_slider_changes_the_output(player, window, qtbot):
    player.set_stage("edges")
    settle(player, qtbot)
    before = player.processedView.image().copy()
    slider = player.panel.editors["filter.sigma_x"].slider
    slider.setValue(4.0)
    qtbot.waitUntil(lambda: player.reply.request.params.get("filter.sigma_x") == 4.0, timeout=WAIT_MS)
    settle(player, qtbot)
    after = player.processedView.image()
    assert not np.array_equal(before, after)
    assert window.session.modified and "*" in player.presetLabel.text()


def test_every_intermediate_can_be_shown(player, window, qtbot):
    stage_menu = window.menuStage.actions()
    assert [a.text() for a in stage_menu] == [label for _, label in player.stage_names()]
    for name in IMAGE_NAMES:
        player.set_stage(name)
        settle(player, qtbot)
        assert player.reply.request.prepare[0] == name
        image = player.processedView.image()
        assert image is not None and image.shape[:2] == window.session.scan.shape
        assert player.plotView.isVisible() == (name in ("sliced", "spectrum"))
    window.actionPreviousStage.trigger()
    assert player.stage() == IMAGE_NAMES[-2]


def test_click_on_the_image_sets_the_seed(player, window, qtbot):
    x, y = (float(v) for v in phantom().seed_xy)
    view = player.originalView
    qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=view_point(view, x, y))
    seed = window.session.params.get("mask.seed")
    assert seed == pytest.approx((x, y), abs=0.6)
    qtbot.waitUntil(lambda: player.reply.result.seed_source == "preset", timeout=WAIT_MS)
    assert player.reply.result.seed_xy == pytest.approx(seed)
    assert player.originalView.layer_items("seed")
    qtbot.keyClick(view, Qt.Key_A)
    assert window.session.params.get("mask.seed") is None


def test_drag_a_box_cuts_a_template(player, window, qtbot):
    settle(player, qtbot)
    mask = player.reply.result.mask
    mx, my = next(xy for xy in phantom().truth[0].markers_xy if mask[int(round(xy[1])), int(round(xy[0]))])
    view = player.processedView
    view.setFocus()
    qtbot.keyClick(view, Qt.Key_T)
    assert player.templateModeButton.isChecked() and view.box_mode()
    start, end = view_point(view, mx - 4.5, my - 4.5), view_point(view, mx + 4.5, my + 4.5)
    qtbot.mousePress(view.viewport(), Qt.LeftButton, pos=start)
    qtbot.mouseMove(view.viewport(), pos=QPoint((start.x() + end.x()) // 2, (start.y() + end.y()) // 2))
    qtbot.mouseMove(view.viewport(), pos=end)
    qtbot.mouseRelease(view.viewport(), Qt.LeftButton, pos=end)
    refs = window.session.params.get("templates.templates")
    assert len(refs) == 1
    if not window.session.params.enabled("templates"):
        qtbot.mouseClick(player.panel.widget_for("templates.enabled"), Qt.LeftButton)
    assert window.session.params.enabled("templates")
    assert refs[0].size == 9 and refs[0].center == pytest.approx((mx, my), abs=0.6)
    editor = player.panel.editors["templates.templates"]
    assert len(editor.thumbnails) == 1
    qtbot.waitUntil(lambda: "templates" not in player.reply.result.reasons, timeout=WAIT_MS)
    found = player.reply.result.template_candidates.xy
    assert len(found) and np.hypot(*(found - [mx, my]).T).min() < 1.5  # the template finds its marker
    editor.delete_buttons[0].click()
    assert window.session.params.get("templates.templates") == ()


def test_save_and_reload_a_preset(player, window, qtbot, tmp_path, monkeypatch):
    path = tmp_path / "tuned.json"
    player.panel.editors["edges.high_threshold"].slider.setValue(120.0)
    assert window.session.modified
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(path))
    window.actionSaveParams.trigger()  # built-in parameters: Save asks where (Save as)
    assert path.is_file() and not window.session.modified
    assert window.session.preset_path == path and "tuned" in player.presetLabel.text()
    tuned = window.session.params
    player.panel.editors["edges.high_threshold"].slider.setValue(150.0)
    asked = []
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: asked.append(a[2]) or dialogs.CANCEL)
    window.actionOpenParams.trigger()  # unsaved change: asked first; Cancel keeps everything
    assert asked and "unsaved" in asked[0]
    assert window.session.params.get("edges.high_threshold") == 150.0
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)
    monkeypatch.setattr(dialogs, "open_file", lambda *a: str(path))
    window.actionOpenParams.trigger()
    assert window.session.params == tuned and not window.session.modified
    assert player.panel.editors["edges.high_threshold"].value() == 120.0
    assert window.settings.last_preset() == str(path)


def test_run_over_the_scan_saves_detections(player, window, qtbot, tmp_path, monkeypatch):
    path = tmp_path / "detections.json"
    monkeypatch.setattr(dialogs, "save_file", lambda *a: str(path))
    qtbot.mouseClick(player.runScanButton, Qt.LeftButton)
    assert player.job is not None and player.cancelJobButton.isEnabled()
    qtbot.waitUntil(lambda: player.job is None, timeout=60_000)
    points = load_points(path)
    check_matches_scan(points, window.session.scan, path)
    assert points.kind == "detections" and points.scan == phantom().name
    assert sum(len(f.points) for f in points.frames) > 0
    assert "Saved detections" in player.jobLabel.text()
    assert player.jobProgress.isTextVisible() and player.jobProgress.value() == player.jobProgress.maximum()


def test_cancelled_detection_writes_nothing(player, qtbot, tmp_path):
    path = tmp_path / "never.json"
    task = player.detect_to(path)
    task.cancel()
    qtbot.waitUntil(lambda: player.job is None, timeout=60_000)
    assert not path.exists()
    assert "Cancelled" in player.jobLabel.text()
    assert not player.jobProgress.isTextVisible()  # idle: no "0%"


def test_export_the_overlay_as_mp4(player, qtbot, tmp_path):
    path = tmp_path / "overlay.mp4"
    player.export_to(path)
    qtbot.waitUntil(lambda: player.job is None, timeout=60_000)
    capture = cv2.VideoCapture(str(path))
    count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, frame = capture.read()
    capture.release()
    assert ok and count == phantom().n_frames
    rows, cols = phantom().frames.shape[1:]
    assert frame.shape[:2] == (2 * rows, 2 * cols)


def test_a_late_result_never_overwrites_a_newer_one(player, qtbot):
    settle(player, qtbot)
    shown = player.reply
    late = ChainReply(shown.request.__class__(shown.request.seq - 1, shown.request.scan_key, 5,
                                              shown.request.image, shown.request.spacing_mm,
                                              shown.request.params), shown.result)
    player._on_reply(late)
    assert player.reply is shown
    stale_scan = ChainReply(shown.request.__class__(10**9, shown.request.scan_key - 1, 0, shown.request.image,
                                                    shown.request.spacing_mm, shown.request.params), shown.result)
    player._on_reply(stale_scan)
    assert player.reply is shown


def test_views_zoom_and_pan_together(player, window, qtbot):
    window.actionZoomIn.trigger()
    window.actionZoomIn.trigger()
    a, b = player.originalView, player.processedView
    assert a.zoom() == pytest.approx(b.zoom()) and not a.is_fitted()
    a.horizontalScrollBar().setValue(a.horizontalScrollBar().maximum())
    assert b.horizontalScrollBar().value() == a.horizontalScrollBar().value()
    window.actionZoomFit.trigger()
    assert a.is_fitted()


def test_status_bar_shows_the_value_under_the_cursor(player, window, qtbot):
    settle(player, qtbot)
    view = player.originalView
    qtbot.mouseMove(view.viewport(), pos=view_point(view, 60.0, 80.0))
    match = re.fullmatch(r"x (\S+)  y (\S+)  value (\S+)  \(gray (\d+)\)", window.cursorStatus.text())
    assert match, window.cursorStatus.text()
    x, y, value, gray = (float(v) for v in match.groups())
    assert (x, y) == pytest.approx((60.0, 80.0), abs=0.5)  # one screen pixel at the fitted zoom
    scan = window.session.scan
    assert value == pytest.approx(float(scan.frames[0, 80, 60]), rel=1e-4)
    assert gray == scan.display(0)[80, 60]
    assert window.cursorStatus.isVisible()
    view.cursor_left.emit()
    assert window.cursorStatus.text() == "" and not window.cursorStatus.isVisible()  # room for messages


def test_scanner_mode_is_kept_across_a_scan_without_acquisition_times(window, qtbot):
    player = window.page("player")
    assert player.scannerCheck.isChecked()
    with qtbot.waitSignal(player.rendered, timeout=WAIT_MS):
        window.session.set_scan(Scan.from_arrays(np.zeros((3, 20, 20), np.float32), name="no times"))
    assert not player.scannerCheck.isEnabled() and player.scannerCheck.isChecked()
    assert player.playback.mode == "fixed" and player.baseFpsSpin.isEnabled()
    with qtbot.waitSignal(player.rendered, timeout=WAIT_MS):
        window.session.set_scan(phantom().to_scan())
    assert player.scannerCheck.isEnabled() and player.playback.mode == "scanner"
    assert not player.baseFpsSpin.isEnabled()


def test_real_series_plays_in_the_player(window, qtbot, kcl_series, screenshot_dir):
    player = window.page("player")
    kcl = preset_path("kcl")
    if kcl.is_file():
        assert player.load_preset_file(kcl)
    rendered = []
    player.rendered.connect(rendered.append)
    window.open_scan(kcl_series)
    qtbot.waitUntil(lambda: not window.reading() and bool(rendered), timeout=60_000)
    scan = window.session.scan
    assert scan.n_frames == 100 and scan.shape == (320, 320)
    assert player.scannerCheck.isEnabled()
    assert player.playback.mode == "scanner" and not player.baseFpsSpin.isEnabled()  # the scan's own rate
    player.seek(5)
    settle(player, qtbot)
    assert player.reply.request.frame == 5
    if kcl.is_file():  # kcl.json's search window: the edges are computed in it, and it is drawn
        player.set_stage("edges")
        settle(player, qtbot)
        assert player.reply.result.window is not None
        assert "search window" in player.processedTitle.text()
        assert len(player.processedView.layer_items("window")) == 1
        window.grab().save(str(screenshot_dir / "player_real_window.png"))
        player.set_stage("overlay")
        settle(player, qtbot)
        assert not player.processedView.layer_items("window")
    player.seek(0)  # the markers are in the early frames
    settle(player, qtbot)
    window.grab().save(str(screenshot_dir / "player_real.png"))
    assert window.settings.recent_scans()[0] == str(kcl_series.resolve())


def test_processing_can_be_switched_off_for_plain_playback(player, qtbot):
    player.processCheck.setChecked(False)
    settle(player, qtbot)
    player.seek(3)
    assert "chain is off" in player.processedTitle.text()
    assert np.array_equal(player.processedView.image(), player.originalView.image())


class ResizeCounter(QObject):
    """Counts resize events of the viewports it watches; past ``limit`` it turns their scroll
    bars off, so that views toggling them for ever fail the test instead of hanging it."""

    def __init__(self, views, limit=60):
        super().__init__()
        self.views, self.limit, self.count, self.blown = views, limit, 0, False
        for view in views:
            view.viewport().installEventFilter(self)

    def eventFilter(self, obj, event):
        if event.type() == QEvent.Resize:
            self.count += 1
            if self.count >= self.limit and not self.blown:
                self.blown = True
                for view in self.views:
                    view.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
                    view.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        return False


def test_fitted_views_settle_at_every_window_size(player, window, qtbot):
    settle(player, qtbot)
    views = player.image_views()
    assert all(v.horizontalScrollBarPolicy() == Qt.ScrollBarAsNeeded for v in views)  # no workaround
    counter = ResizeCounter(views)
    restless = []
    # sizes at which the fitted views of the old ImageView toggled their scroll bars for ever
    for width, height in [(1164, 913), (1199, 958), (1262, 931), (1290, 976), (1367, 967), (1500, 950)]:
        window.resize(width, height)
        qtbot.wait(30)
        counter.count = 0
        qtbot.wait(60)
        if counter.count:
            restless.append((width, height, counter.count))
        assert all(v.is_fitted() for v in views)
        assert not any(v.horizontalScrollBar().isVisible() or v.verticalScrollBar().isVisible() for v in views)
    assert not counter.blown and restless == []


def test_frame_score_is_the_whole_scan_score_of_that_frame(scored_player, window, qtbot):
    expected = score_run(phantom().truth_points(), detect_scan(phantom().to_scan(), window.session.params))
    rows = {row.frame: row for row in expected.frames}
    differs = 0
    for k in range(16):  # frames in order, as the tracking stage's prior needs them
        scored_player.seek(k)
        settle(scored_player, qtbot)
        if k not in (0, 9, 12, 15):
            continue
        result = scored_player.reply.result
        assert scored_player.reply.request.frame == k
        differs += len(result.markers.xy) != len(result.detected_xy)
        score, row = scored_player.live_score.frame_score, rows[k]
        assert score.frame == k
        assert (score.n_correct, score.n_missed, score.n_incorrect) == (row.n_correct, row.n_missed, row.n_incorrect)
        assert score.mean_error_mm == pytest.approx(row.mean_error_mm, nan_ok=True)
        assert scored_player.live_score.frameRecall.text() == percent_text(row.recall)
        assert scored_player.live_score.framePrecision.text() == percent_text(row.precision)
    assert differs  # frames where the wire dropped grouped markers: only the detections are scored


def test_score_marks_are_redrawn_with_the_frame(scored_player, qtbot):
    view = scored_player.processedView
    status = scored_player.live_score.point_status
    marks = len(view.layer_items(STATUS_LAYER))
    assert status is not None and status.frame == 0 and marks > 0
    scored_player.render_processed()  # a redraw without a new reply keeps them
    assert len(view.layer_items(STATUS_LAYER)) == marks
    scored_player.set_stage("candidates")
    settle(scored_player, qtbot)
    assert len(view.layer_items(STATUS_LAYER)) == marks
    scored_player.seek(9)
    settle(scored_player, qtbot)
    assert scored_player.live_score.point_status.frame == 9
    assert view.layer_items(STATUS_LAYER)
    scored_player.processCheck.setChecked(False)  # no detections shown, no marks
    assert view.layer_items(STATUS_LAYER) == []


def test_chain_runner_keeps_the_tracking_prior_unless_detection_parameters_change():
    from utmr.gui.latest import ChainRequest
    from utmr.gui.player_page import ChainRunner
    from utmr.pipeline import apply_overrides, load_preset

    scan = generate_phantom("low_contrast", seed=1, n_frames=4).to_scan()
    params = load_preset(preset_path("phantom"))
    runner = ChainRunner()

    def run(frame, p):
        return runner(ChainRequest(0, 1, frame, scan.display(frame), scan.pixel_spacing_mm, p))

    for frame in range(3):
        in_order = run(frame, params)
    assert "tracking" not in in_order.reasons
    cosmetic = run(2, apply_overrides(params, ["risk.safe_mm=6"]))  # the risk colours: same prior
    assert "tracking" not in cosmetic.reasons
    assert cosmetic.detected_xy == pytest.approx(in_order.detected_xy)
    detection = run(2, apply_overrides(params, ["risk.safe_mm=6", "tracking.min_peak=1.5"]))
    assert detection.reasons["tracking"] == "no previous frame"  # tracked afresh from here
    assert "tracking" not in run(3, apply_overrides(params, ["risk.safe_mm=6", "tracking.min_peak=1.5"])).reasons


def test_chain_runner_keeps_a_bounded_number_of_tracks(monkeypatch):
    from utmr.gui import player_page
    from utmr.gui.latest import ChainRequest
    from utmr.pipeline import apply_overrides, load_preset

    monkeypatch.setattr(player_page, "MAX_TRACKS", 3)
    scan = generate_phantom("low_contrast", seed=1, n_frames=6).to_scan()
    params = load_preset(preset_path("phantom"))
    runner = player_page.ChainRunner()
    for frame in (0, 1, 2, 3, 4, 1):  # a jump back to frame 1 at the end: its track is the newest
        runner(ChainRequest(0, 1, frame, scan.display(frame), scan.pixel_spacing_mm, params))
    assert list(runner.history.tracks) == [3, 4, 1]
    moved = runner(ChainRequest(0, 1, 2, scan.display(2), scan.pixel_spacing_mm,
                                apply_overrides(params, ["wire.border_margin_px=3"])))
    assert moved.reasons["tracking"] == "no previous frame"  # the wire stage picks what a track keeps


def test_chain_runner_builds_the_prior_of_a_frame_it_jumps_to():
    from utmr.gui.latest import ChainRequest
    from utmr.gui.player_page import ChainRunner
    from utmr.pipeline import load_preset

    scan = generate_phantom("good_contrast", seed=0, n_frames=14).to_scan()
    params = load_preset(preset_path("phantom"))
    expected = detect_scan(scan, params)
    runner = ChainRunner()
    jumped = runner(ChainRequest(0, 1, 10, scan.display(10), scan.pixel_spacing_mm, params, frames=scan.display))
    assert "tracking" not in jumped.reasons and "motion" not in jumped.reasons
    assert jumped.detected_xy == pytest.approx(expected.frames[10].points)  # frames 0-9 ran first (motion.frames)
    assert sorted(runner.history.tracks) == list(range(0, 11))
    later = runner(ChainRequest(0, 1, 13, scan.display(13), scan.pixel_spacing_mm, params, frames=scan.display))
    assert "motion" not in later.reasons and sorted(runner.history.tracks) == list(range(0, 14))  # 11, 12 first


def test_the_page_builds_missing_priors_only_while_paused(player, qtbot):
    assert player.prior_source() is not None and not player.playback.playing
    assert player.prior_source()(3) == pytest.approx(player.scan.display(3))
    qtbot.mouseClick(player.playButton, Qt.LeftButton)
    assert player.playback.playing and player.prior_source() is None  # skipped frames stay skipped
    qtbot.mouseClick(player.playButton, Qt.LeftButton)
    assert player.prior_source() is not None


def test_save_as_without_the_suffix_asks_before_replacing(player, window, tmp_path, monkeypatch):
    existing = tmp_path / "mypreset.json"
    existing.write_text("mine\n")
    monkeypatch.setattr(dialogs, "save_file", real_save_file)
    monkeypatch.setattr(dialogs, "save_name", lambda *a: (str(tmp_path / "mypreset"), "Presets (*.json)"))
    asked = []
    monkeypatch.setattr(dialogs, "confirm", lambda parent, title, text: asked.append(text) or False)
    player.panel.set_value("edges.high_threshold", 120.0)
    window.actionSaveParamsAs.trigger()
    assert asked == [f"{existing} already exists. Replace it?"]
    assert existing.read_text() == "mine\n" and window.session.modified  # No: untouched, nothing saved
    monkeypatch.setattr(dialogs, "confirm", lambda *a: True)
    window.actionSaveParamsAs.trigger()
    assert load_preset(existing) == window.session.params and window.session.preset_path == existing
    monkeypatch.setattr(dialogs, "save_name", lambda *a: (str(tmp_path / "fresh"), "Presets (*.json)"))
    monkeypatch.setattr(dialogs, "confirm", lambda *a: pytest.fail("asked about a new file"))
    assert player.save_preset_as() and (tmp_path / "fresh.json").is_file()


def test_export_without_the_suffix_asks_before_replacing(player, tmp_path, monkeypatch):
    existing = tmp_path / "clip.mp4"
    existing.write_bytes(b"old")
    monkeypatch.setattr(dialogs, "save_file", real_save_file)
    monkeypatch.setattr(dialogs, "save_name", lambda *a: (str(tmp_path / "clip"), "MP4 video (*.mp4)"))
    monkeypatch.setattr(dialogs, "confirm", lambda *a: False)
    player.export_video()
    assert player.job is None and existing.read_bytes() == b"old"
    monkeypatch.setattr(dialogs, "save_name", lambda *a: (str(tmp_path / "detections"), "Points files (*.json)"))
    (tmp_path / "detections.json").write_text("keep\n")
    player.detect_all()
    assert player.job is None and (tmp_path / "detections.json").read_text() == "keep\n"


def test_the_spectrum_has_no_image_marks_and_a_plain_frequency_axis(scored_player, window, qtbot, screenshot_dir):
    player = scored_player
    assert player.processedView.layer_items(STATUS_LAYER) and player.processedView.layer_items("seed")
    player.set_stage("spectrum")
    settle(player, qtbot)
    view = player.processedView
    assert not view.layer_items(STATUS_LAYER) and not view.layer_items("seed") and not view.layer_items("markers")
    assert player.originalView.layer_items("seed")  # the original frame keeps its seed
    player.live_score.statuses_changed.emit(player.live_score.point_status)  # a later score: still none
    assert not view.layer_items(STATUS_LAYER)
    axis = player.plotView.getAxis("bottom")
    assert axis.autoSIPrefixScale == 1.0 and "x0.001" not in axis.labelString()
    ticks = [float(t) for t in axis.tickStrings([-0.4, 0.0, 0.4], axis.autoSIPrefixScale, 0.2)]
    assert ticks == [-0.4, 0.0, 0.4]  # cycles/px, not milli-cycles
    window.grab().save(str(screenshot_dir / "player_spectrum.png"))
    player.set_stage("overlay")
    settle(player, qtbot)
    assert view.layer_items(STATUS_LAYER)


def test_a_long_reason_is_readable_whole(player, window, qtbot, screenshot_dir):
    assert player.load_preset_file(preset_path("kcl"))  # its seed lies outside the phantom
    settle(player, qtbot)
    why = reason_summary(player.reply.result.reasons)
    assert "outside" in why and len(why) > 150
    label, scroll = player.resultLabel, player.resultScroll
    assert label.toolTip() == why and why in label.text()
    assert scroll.widget() is label and label.height() >= label.heightForWidth(label.width())  # laid out whole
    assert scroll.height() == player.timingLabel.height()  # a fixed height: the views do not jump
    scroll.verticalScrollBar().setValue(scroll.verticalScrollBar().maximum())
    qtbot.wait(20)
    window.grab().save(str(screenshot_dir / "player_long_reason.png"))
