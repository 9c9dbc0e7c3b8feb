"""The main window, offscreen: pages, menus and shortcuts, status bar, remembered settings, the
``utmr gui`` command."""

import functools

import pytest
from PyQt5.QtWidgets import QLabel, QMessageBox

from utmr.cli import build_parser, main
from utmr.gui import dialogs
from utmr.gui.app import PHANTOM_TRUTH_LABEL, create_window, phantom_preset
from utmr.gui.main_window import PAGES, MainWindow, PageEntry, PlaceholderPage, build_page
from utmr.gui.session import Session
from utmr.gui.settings import MAX_RECENT, Settings
from utmr.phantom import generate_phantom
from utmr.resources import preset_path

WAIT_MS = 30_000


@functools.lru_cache(maxsize=1)
def small():
    return generate_phantom("good_contrast", n_frames=6)


@functools.lru_cache(maxsize=1)
def small_phantom():
    return small().to_scan()


def close(window, monkeypatch):
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.DISCARD)
    monkeypatch.setattr(dialogs, "confirm", lambda *a: True)
    assert window.close()
    window.deleteLater()


@pytest.fixture
def settings(tmp_path):
    return Settings.at_file(tmp_path / "settings.ini")


@pytest.fixture
def window(qtbot, settings, monkeypatch):
    win = MainWindow(settings=settings)
    win.resize(1400, 900)
    win.show()
    qtbot.waitExposed(win)
    yield win
    close(win, monkeypatch)


def test_every_page_is_listed_and_reachable_by_keyboard(window, qtbot):
    titles = [window.pageList.item(i).text() for i in range(window.pageList.count())]
    assert titles == ["Converter", "Player & processing", "Labeller", "Comparison"]
    assert [e.key for e in PAGES] == ["converter", "player", "labeller", "compare"]
    shortcuts = {a.shortcut().toString(): a for a in window.menuPages.actions()}
    for i, entry in enumerate(PAGES):
        shortcuts[f"Ctrl+{i + 1}"].trigger()
        assert window.current_key() == entry.key and window.pageList.currentRow() == i
    window.pageList.setCurrentRow(0)
    assert window.pageStack.currentWidget() is window.page("converter")


def test_a_page_not_built_yet_says_so_plainly(qtbot):
    page = build_page(PageEntry("compare", "Comparison", None), Session(), None, None)
    qtbot.addWidget(page)
    assert isinstance(page, PlaceholderPage)
    assert "comparison page not built yet" in page.findChild(QLabel, "placeholderLabel").text()
    broken = build_page(PageEntry("x", "Broken", "utmr.gui.no_such_page:Page"), Session(), None, None)
    qtbot.addWidget(broken)
    assert "not available" in broken.findChild(QLabel, "placeholderLabel").text()


def test_menus_hold_the_actions_with_their_shortcuts(window):
    expected = {
        window.actionOpenFolder: "Ctrl+O", window.actionOpenFile: "Ctrl+Shift+O",
        window.actionOpenParams: "Ctrl+L", window.actionSaveParams: "Ctrl+S",
        window.actionSaveParamsAs: "Ctrl+Shift+S", window.actionQuit: "Ctrl+Q",
        window.actionZoomIn: "Ctrl+=", window.actionZoomOut: "Ctrl+-", window.actionZoomFit: "Ctrl+0",
        window.actionShortcuts: "F1",
    }
    for action, keys in expected.items():
        assert action.shortcut().toString() == keys, action.text()
    file_menu = [a.text() for a in window.menuFile.actions()]
    assert "&Recent scans" in file_menu and "&Quit" in file_menu
    assert window.menuStage.actions() and window.menuRecent.isEnabled() is False
    help_menu = [a.text() for a in window.menuHelp.actions()]
    assert help_menu == ["&Keyboard shortcuts", "&About utmr"]


def test_opening_a_scan_updates_status_bar_recent_list_and_folders(window, qtbot, settings, tmp_path):
    from utmr.convert import convert_scan

    folder = tmp_path / "pngs"
    convert_scan(small_phantom(), folder, video=False)
    task = window.open_scan(folder)
    assert task is not None
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert window.session.scan.n_frames == 6
    assert window.scanStatus.text() == f"scan: {folder.name}"
    assert window.frameStatus.text().startswith("frame 1/6")
    assert settings.recent_scans() == [str(folder.resolve())]
    assert settings.folder("scan") == str(folder)
    recent = [a.text() for a in window.menuRecent.actions()]
    assert recent[0].endswith(str(folder.resolve())) and window.menuRecent.isEnabled()
    assert window.current_key() == "player"


def test_a_bad_scan_is_reported_not_raised(window, qtbot, tmp_path, monkeypatch):
    shown = []
    monkeypatch.setattr(dialogs, "error", lambda parent, title, text: shown.append(text))
    window.open_scan(tmp_path / "nothing here")
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert shown and "no such file or folder" in shown[0]
    assert window.session.scan is None


def test_recent_scans_keep_the_newest_first_without_repeats(settings, tmp_path):
    folders = []
    for i in range(MAX_RECENT + 2):
        folders.append(tmp_path / f"s{i}")
        folders[-1].mkdir()
        settings.add_recent_scan(folders[-1])
    settings.add_recent_scan(folders[3])
    recent = settings.recent_scans()
    assert len(recent) == MAX_RECENT and recent[0] == str(folders[3].resolve())
    assert len(set(recent)) == len(recent)


def test_geometry_page_and_preset_are_remembered(qtbot, settings, tmp_path, monkeypatch):
    first = MainWindow(settings=settings)
    first.resize(1450, 820)
    first.show()
    qtbot.waitExposed(first)
    first.show_page("converter")
    preset = tmp_path / "p.json"
    first.page("player").save_preset_to(preset)
    close(first, monkeypatch)
    again = Settings.at_file(tmp_path / "settings.ini")
    assert again.last_preset() == str(preset.resolve()) and again.page() == "converter"
    second = MainWindow(settings=again)
    try:
        assert (second.size().width(), second.size().height()) == (1450, 820)
        assert second.current_key() == "converter"
    finally:
        close(second, monkeypatch)


def test_quit_asks_about_unsaved_parameters_and_can_be_refused(window, monkeypatch):
    player = window.page("player")
    player.panel.set_value("edges.low_threshold", 10.0)
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: dialogs.CANCEL)
    window.actionQuit.trigger()
    assert window.isVisible()  # refused: the window stays


def test_workbench_starts_on_the_phantom_with_its_preset(qtbot, settings, monkeypatch):
    window = create_window(None, None, settings=settings)
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    params, path, name = phantom_preset()
    assert window.session.scan.name.startswith("phantom-good_contrast")
    assert window.session.params == params and window.session.preset_name == name
    assert not window.session.modified
    assert window.isVisible() and window.current_key() == "player"
    live = window.page("player").live_score
    assert live.live is not None and live.live.truth.n_frames == window.session.scan.n_frames
    assert "phantom's own truth" in live.truthLabel.text()
    close(window, monkeypatch)


def test_each_scan_opened_gets_a_preset_that_fits_it(qtbot, settings, kcl_series, tmp_path, monkeypatch,
                                                     screenshot_dir):
    from utmr.convert import convert_scan

    window = create_window(kcl_series, None, settings=settings)  # fresh settings: no last preset
    qtbot.waitUntil(lambda: not window.reading(), timeout=60_000)
    player = window.page("player")
    assert window.session.preset_path == preset_path("kcl") and not window.session.modified
    assert "chose the shipped preset kcl, made for 320 x 320 frames" in window.message()
    assert "chose the shipped preset kcl" in player.presetLabel.text()
    assert settings.last_preset() == str(preset_path("kcl").resolve())
    folder = tmp_path / "phantom_pngs"
    convert_scan(small_phantom(), folder, video=False)
    window.open_scan(folder)  # the last preset, kcl, has its seed outside the 132 x 192 phantom
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert window.session.preset_path == preset_path("phantom")
    assert "the parameters kcl do not fit (the flood-fill seed (160, 230) lies outside the 132 x 192 frame)" \
        in window.message()
    assert window.messageLabel.toolTip() == window.message()  # the whole text, however it is cut
    qtbot.wait(50)
    window.grab().save(str(screenshot_dir / "preset_chosen_for_scan.png"))
    assert player.load_preset_file(preset_path("kcl"))  # asked for by name: used, and said not to fit
    assert "Do not fit this scan: the flood-fill seed (160, 230) lies outside" in player.presetLabel.text()
    assert player.presetLabel.isVisible()
    qtbot.wait(50)
    window.grab().save(str(screenshot_dir / "preset_does_not_fit.png"))
    window.actionOpenPhantom.trigger()  # the built-in phantom always comes with its own preset
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert window.session.preset_path == preset_path("phantom")
    assert "Do not fit" not in player.presetLabel.text()
    close(window, monkeypatch)


def test_unsaved_parameters_that_do_not_fit_are_asked_about(window, qtbot, tmp_path, monkeypatch):
    from utmr.convert import convert_scan

    player = window.page("player")
    player.load_preset_file(preset_path("kcl"))
    player.panel.set_value("edges.low_threshold", 60.0)
    folder = tmp_path / "phantom_pngs"
    convert_scan(small_phantom(), folder, video=False)
    asked = []
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: asked.append(a[2]) or dialogs.CANCEL)
    window.open_scan(folder)
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert asked and "switching to the parameters phantom" in asked[0]
    assert window.session.preset_name == "kcl" and window.session.modified  # Cancel: kept as they were
    assert "kept the parameters kcl * although the flood-fill seed (160, 230) lies outside" in window.message()
    assert "Do not fit this scan" in player.presetLabel.text()


def test_edits_made_while_the_phantom_is_made_are_asked_about(window, qtbot, monkeypatch):
    player = window.page("player")
    player.load_preset_file(preset_path("kcl"))
    asked = []
    monkeypatch.setattr(dialogs, "save_discard_cancel", lambda *a: asked.append(a[2]) or dialogs.CANCEL)
    window.actionOpenPhantom.trigger()
    player.panel.set_value("edges.low_threshold", 61.0)  # while the phantom is being made
    qtbot.waitUntil(lambda: not window.reading(), timeout=WAIT_MS)
    assert asked and "using the phantom's preset" in asked[0]
    assert window.session.preset_name == "kcl" and window.session.params["edges"]["low_threshold"] == 61.0
    assert "kept the unsaved parameters kcl" in window.message()


def test_a_named_preset_is_used_for_the_first_scan_whatever_it_fits(qtbot, settings, kcl_series, monkeypatch):
    window = create_window(kcl_series, preset_path("phantom"), settings=settings)
    qtbot.waitUntil(lambda: not window.reading(), timeout=60_000)
    assert window.session.preset_path == preset_path("phantom")
    text = window.page("player").presetLabel.text()
    assert "Do not fit this scan: it was made for 132 x 192 frames, not 320 x 320" in text
    close(window, monkeypatch)


def test_status_messages_never_run_into_the_permanent_labels(window, qtbot):
    long = "Labels saved to /a/rather/long/folder/name/labels.truth.json; every change is saved there now. " * 3
    window.session.say(long)
    window.session.set_scan(small_phantom())
    qtbot.wait(20)
    label = window.messageLabel
    right = label.mapTo(window, label.rect().topRight()).x()
    first = min(w.mapTo(window, w.rect().topLeft()).x() for w in (window.scanStatus, window.frameStatus))
    assert right < first
    assert label.text().endswith("…") and label.toolTip() == long and window.message() == long


def test_labeller_and_comparison_pages_follow_the_session_scan(window, qtbot, screenshot_dir):
    window.page("player").apply_preset(*phantom_preset())
    window.session.set_scan(small_phantom(), small().truth_points(), PHANTOM_TRUTH_LABEL)
    labeller = window.page("labeller").labeler
    assert labeller.scan is small_phantom()
    window.show_page("labeller")
    qtbot.wait(50)
    assert window.page("labeller").image_views()[0].image() is not None
    window.grab().save(str(screenshot_dir / "labeller_page.png"))
    window.show_page("compare")
    compare = window.page("compare")
    assert compare._scan is small_phantom()
    assert compare.truth.kind == "truth" and compare.truth.n_frames == 6  # the phantom's own
    assert compare.truthLabel.text().startswith("truth: the phantom's own truth")
    assert compare.runChainButton.isEnabled()
    qtbot.wait(50)
    assert_no_layout_gap(compare)
    with qtbot.waitSignal(compare.runs_changed, timeout=WAIT_MS):
        compare.runChainButton.click()
    qtbot.waitUntil(lambda: not compare.busy(), timeout=WAIT_MS)
    assert len(compare.runs) == 1
    compare.frameView.fit_to_window()
    qtbot.wait(50)
    window.grab().save(str(screenshot_dir / "main_window_compare.png"))
    assert_no_layout_gap(compare)


def assert_no_layout_gap(page):
    """The splitter with the table, plots and frames takes the page's height below the two
    button rows (they used to stretch into a large empty band)."""
    buttons_bottom = page.runChainButton.mapTo(page, page.runChainButton.rect().bottomLeft()).y()
    splitter_top = page.mainSplitter.mapTo(page, page.mainSplitter.rect().topLeft()).y()
    assert splitter_top - buttons_bottom < 24
    assert page.mainSplitter.height() > 0.8 * page.height()
    assert page.truthButton.mapTo(page, page.truthButton.rect().topLeft()).y() < 24


def test_phantom_truth_does_not_replace_a_truth_the_user_loaded(window, qtbot):
    compare = window.page("compare")
    mine = small().truth_points()
    assert compare.set_truth(mine, "/data/mine.json")
    window.session.set_scan(small_phantom(), small().truth_points(), PHANTOM_TRUTH_LABEL)
    assert compare.truth is mine and "mine.json" in compare.truthLabel.text()


def test_shortcut_help_lists_the_keys(window, qtbot):
    window.actionShortcuts.trigger()
    boxes = [b for b in window.findChildren(QMessageBox) if b.isVisible()]
    assert len(boxes) == 1
    for key in ("Space", "Home / End", "[ / ]", "Ctrl+R", "Ctrl+E", "Ctrl+wheel", "Ctrl+1"):
        assert key in boxes[0].text()
    boxes[0].close()


def test_gui_command_is_registered_and_refuses_a_missing_path(tmp_path, capsys):
    parser = build_parser()
    args = parser.parse_args(["gui", str(tmp_path), "--preset", "p.json"])
    assert args.path == str(tmp_path) and args.preset == "p.json"
    assert main(["gui", str(tmp_path / "missing")]) == 1
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["gui", "--preset", str(tmp_path / "nope.json")]) == 1
