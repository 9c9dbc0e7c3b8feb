"""The labeller page: :class:`utmr.labeler.widget.LabelerWidget` inside the workbench.

The page only connects the widget to the session: it labels the session's scan, pre-labels
with the session's parameters, and reports its frame, cursor and messages to the status bar.
Before another scan replaces unsaved labels, the widget asks to save them; if the user cancels,
the labeller keeps its scan (and says so).
"""

from __future__ import annotations

from PyQt5.QtWidgets import QVBoxLayout, QWidget

from utmr.gui.session import Session
from utmr.gui.settings import Settings
from utmr.labeler.widget import LabelerWidget
from utmr.scan import Scan


class LabellerPage(QWidget):
    """The labeller, following the session's scan and parameters."""

    def __init__(self, session: Session, settings: Settings, parent: QWidget | None = None):
        super().__init__(parent)
        self.session = session
        self.settings = settings
        self.labeler = LabelerWidget(self)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.labeler)
        session.scan_changed.connect(self.set_scan)
        session.params_changed.connect(self._params_changed)
        session.preset_changed.connect(lambda: self._params_changed(session.params))
        self.labeler.frame_changed.connect(self._frame_changed)
        self.labeler.cursor_moved.connect(self._cursor_moved)
        self.labeler.cursor_left.connect(lambda: session.set_cursor(None, None))
        self.labeler.message.connect(session.say)

    def set_scan(self, scan: Scan) -> None:
        """Label ``scan`` (after the labeller has asked about unsaved labels of the last one)."""
        if self.labeler.model is not None and not self.labeler.can_close():
            self.session.say(f"The labeller keeps {self.labeler.scan.name}: its labels are not saved")
            return
        self.labeler.set_scan(scan)
        self._params_changed(self.session.params)

    def _params_changed(self, params) -> None:
        if self.labeler.scan is not None:
            self.labeler.set_params(params, self.session.preset_title())

    def _frame_changed(self, frame: int) -> None:
        if self.isVisible():
            self.session.set_frame(frame)

    def _cursor_moved(self, x: float, y: float) -> None:
        if self.labeler.model is not None and self.labeler.scan is self.session.scan:
            self.session.set_frame(self.labeler.model.frame)
            self.session.set_cursor(x, y)

    # -- page protocol -------------------------------------------------------------------------

    def activated(self) -> None:
        """The page came to the front: the status bar shows its frame."""
        if self.labeler.model is not None and self.labeler.scan is self.session.scan:
            self.session.set_frame(self.labeler.model.frame)

    def image_views(self) -> list:
        return self.labeler.image_views()

    def can_close(self) -> bool:
        return self.labeler.can_close()

    def shutdown(self) -> None:
        self.labeler.shutdown()
