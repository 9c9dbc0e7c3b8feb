"""What the pages of the workbench share: the scan, the parameters and the status bar's facts.

A :class:`Session` holds the open :class:`~utmr.scan.Scan` (with the truth that came with it,
if any: the built-in phantom's own) and the chain's
:class:`~utmr.pipeline.params.Params` (with the preset file they came from and whether they were
changed since it was loaded or saved) and announces changes with signals. Pages read from it and
write to it; they do not talk to each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PyQt5.QtCore import QObject, pyqtSignal

from utmr.pipeline.params import Params
from utmr.points import PointsFile
from utmr.scan import Scan


@dataclass(frozen=True)
class CursorInfo:
    """The image point under the cursor: ``x``, ``y`` px (sub-pixel), the pixel ``col``/``row``
    it falls in, the frame's value there in rescaled units and the displayed gray level."""

    x: float
    y: float
    col: int
    row: int
    value: float
    gray: int


def cursor_info(scan: Scan, frame: int, x: float, y: float) -> CursorInfo | None:
    """:class:`CursorInfo` for image point ``(x, y)`` of ``frame``, None outside the image."""
    col, row = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
    rows, cols = scan.shape
    if not (0 <= col < cols and 0 <= row < rows and 0 <= frame < scan.n_frames):
        return None
    value = float(scan.frames[frame, row, col])
    gray = int(scan.window.apply(np.array([value], dtype=np.float32))[0])
    return CursorInfo(float(x), float(y), col, row, value, gray)


class Session(QObject):
    """The shared state of one workbench window."""

    scan_changed = pyqtSignal(object)
    params_changed = pyqtSignal(object)
    preset_changed = pyqtSignal()
    frame_changed = pyqtSignal(int)
    cursor_changed = pyqtSignal(object)
    message = pyqtSignal(str)
    page_requested = pyqtSignal(str)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self.scan: Scan | None = None
        self.truth: PointsFile | None = None
        self.truth_label: str | None = None
        self.scan_key = 0
        self.frame = 0
        self.params: Params = Params.defaults()
        self.saved_params: Params = self.params
        self.preset_path: Path | None = None
        self.preset_name: str = "defaults"

    # -- scan ----------------------------------------------------------------------------------

    def set_scan(self, scan: Scan, truth: PointsFile | None = None, truth_label: str | None = None) -> None:
        """Make ``scan`` the open scan (every page follows). ``truth`` is a truth points file
        that comes with the scan itself (the built-in phantom knows where its markers are),
        named ``truth_label`` for the user; None for a scan read from disk."""
        self.scan = scan
        self.truth = truth
        self.truth_label = truth_label if truth is not None else None
        self.scan_key += 1
        self.frame = 0
        self.scan_changed.emit(scan)
        self.frame_changed.emit(0)

    def set_frame(self, index: int) -> None:
        if index != self.frame:
            self.frame = int(index)
            self.frame_changed.emit(self.frame)

    def set_cursor(self, x: float | None, y: float | None) -> None:
        """Report the cursor at image point ``(x, y)`` of the current frame (None: left the image)."""
        info = None
        if self.scan is not None and x is not None and y is not None:
            info = cursor_info(self.scan, self.frame, x, y)
        self.cursor_changed.emit(info)

    # -- parameters ----------------------------------------------------------------------------

    @property
    def modified(self) -> bool:
        """True when the parameters differ from the preset last loaded or saved."""
        return self.params != self.saved_params

    def set_params(self, params: Params) -> None:
        """Change the parameters (the preset becomes modified unless they equal it)."""
        if params == self.params:
            return
        was_modified = self.modified
        self.params = params
        self.params_changed.emit(params)
        if self.modified != was_modified:
            self.preset_changed.emit()

    def load_params(self, params: Params, path: Path | None, name: str) -> None:
        """Parameters just read from ``path`` (None: built in) called ``name``: not modified."""
        self.saved_params = params
        self.preset_path = Path(path) if path is not None else None
        self.preset_name = name
        changed = params != self.params
        self.params = params
        if changed:
            self.params_changed.emit(params)
        self.preset_changed.emit()

    def mark_saved(self, params: Params, path: Path) -> None:
        """The parameters ``params`` were written to ``path``."""
        self.load_params(params, path, Path(path).stem)

    def preset_title(self) -> str:
        """``phantom`` or ``phantom *`` (modified), for titles and the status bar."""
        return f"{self.preset_name}{' *' if self.modified else ''}"

    def show_page(self, key: str) -> None:
        """Ask the window to bring page ``key`` (e.g. ``"player"``) to the front."""
        self.page_requested.emit(key)

    def say(self, text: str) -> None:
        """A short message for the status bar."""
        self.message.emit(text)
