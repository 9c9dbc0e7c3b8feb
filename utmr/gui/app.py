"""Starting the workbench: the Qt application, the window, the first scan and preset.

``utmr`` with no arguments opens the built-in phantom (:func:`phantom_scan_and_truth`) with its
shipped preset (:func:`phantom_preset`) and its own truth in the player's live score;
``utmr gui PATH`` opens the scan at ``PATH`` with the preset last used if it fits the scan, else
the shipped preset that does (:func:`utmr.gui.presets.choose_preset`), or with ``--preset FILE``;
the live score loads a ``truth.json`` found beside it.
"""

from __future__ import annotations

import sys
from pathlib import Path

from PyQt5.QtWidgets import QApplication

from utmr.pipeline.params import Params, load_preset
from utmr.points import PointsFile
from utmr.resources import preset_path
from utmr.scan import Scan

PHANTOM_SCENARIO = "good_contrast"
PHANTOM_PRESET = "phantom"


PHANTOM_TRUTH_LABEL = "the phantom's own truth"
"""How the live score names the phantom's truth, which comes with the phantom, not from a file."""


def phantom_scan() -> Scan:
    """The built-in synthetic phantom scan (scenario ``good_contrast``)."""
    return phantom_scan_and_truth()[0]


def phantom_scan_and_truth() -> tuple[Scan, PointsFile]:
    """The built-in phantom scan and its own truth (a points file of kind truth: every marker
    it drew, on every frame), made in memory."""
    from utmr.phantom import generate_phantom

    phantom = generate_phantom(PHANTOM_SCENARIO)
    return phantom.to_scan(), phantom.truth_points()


def phantom_preset() -> tuple[Params, Path | None, str]:
    """``(params, path, name)`` of the phantom's shipped preset, or the schema defaults (path
    None) while no preset is shipped."""
    path = preset_path(PHANTOM_PRESET)
    if path.is_file():
        return load_preset(path), path, PHANTOM_PRESET
    return Params.defaults(), None, "defaults"


def application() -> QApplication:
    """The running QApplication, created if needed."""
    app = QApplication.instance()
    if app is None:
        app = QApplication(sys.argv[:1])
        app.setOrganizationName("utmr")
        app.setApplicationName("workbench")
    return app


def create_window(path: str | Path | None = None, preset: str | Path | None = None, settings=None):
    """A shown :class:`~utmr.gui.main_window.MainWindow` with the scan at ``path`` (None: the
    phantom) and the preset ``preset`` (None: the phantom's preset for the phantom, else the
    preset last used if it fits the scan, else the shipped preset that fits, else the
    defaults). The scan is read in a worker thread."""
    from utmr.gui.main_window import MainWindow
    from utmr.gui.settings import Settings

    application()
    window = MainWindow(settings=settings or Settings())
    player = window.page("player")
    if preset is not None:
        params = load_preset(preset)
        player.apply_preset(params, Path(preset), Path(preset).stem)
    elif path is None:
        player.apply_preset(*phantom_preset())
    else:
        last = window.settings.last_preset()
        if last is not None:
            player.load_preset_file(last)
    window.show()
    if path is None:
        window.open_phantom(with_preset=False)
    else:
        window.open_scan(path, keep_preset=preset is not None)
    return window


def run(path: str | Path | None = None, preset: str | Path | None = None) -> int:
    """Open the workbench and run it until the window closes; returns the exit status."""
    app = application()
    window = create_window(path, preset)
    status = app.exec_()
    del window
    return int(status)
