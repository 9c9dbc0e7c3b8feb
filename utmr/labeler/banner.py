"""The labeller's state banner: a label whose size never depends on its text.

The banner sits above the image; if it grew or shrank with its text, the image would move
between the moment the user aims at a marker and the click. So it is always exactly
:data:`LINES` lines of its (bold) font high and ignores its text's width; the text is broken
into lines here and the last line elided when it does not fit. The full text is the tooltip.
"""

from __future__ import annotations

from typing import Callable

from PyQt5.QtCore import QEvent, Qt
from PyQt5.QtWidgets import QLabel, QSizePolicy, QWidget

LINES = 2
MARGIN_PX = 3
ELLIPSIS = "…"


def wrap_lines(text: str, width: float, advance: Callable[[str], float], max_lines: int = LINES) -> list[str]:
    """``text`` broken at spaces into at most ``max_lines`` lines of at most ``width``, as
    measured by ``advance(line)``; a line that is still too wide (the last one, when the text
    needs more lines) is cut and ends in "…"."""
    lines: list[str] = []
    for word in text.split():
        if lines and advance(f"{lines[-1]} {word}") <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    head, rest = lines[: max_lines - 1], lines[max_lines - 1:]
    return [_elide(line, width, advance) for line in head + ([" ".join(rest)] if rest else [])]


def _elide(line: str, width: float, advance: Callable[[str], float]) -> str:
    if advance(line) <= width:
        return line
    while line and advance(line + ELLIPSIS) > width:
        line = line[:-1]
    return line.rstrip() + ELLIPSIS


class StateBanner(QLabel):
    """A centred bold banner of fixed height (see the module docstring); set its text with
    :meth:`set_banner_text`."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self._full_text = ""
        font = self.font()
        font.setBold(True)
        self.setFont(font)
        self.setTextFormat(Qt.PlainText)
        self.setAlignment(Qt.AlignCenter)
        self.setMargin(MARGIN_PX)
        self.setSizePolicy(QSizePolicy.Ignored, QSizePolicy.Fixed)
        self._fix_height()

    def set_banner_text(self, text: str) -> None:
        self._full_text = text
        self.setToolTip(text)
        self._fit()

    def banner_text(self) -> str:
        """The full text (the label shows it wrapped, perhaps elided)."""
        return self._full_text

    def _fix_height(self) -> None:
        margins = self.contentsMargins()
        self.setFixedHeight(
            LINES * self.fontMetrics().lineSpacing() + 2 * self.margin() + margins.top() + margins.bottom()
        )

    def _fit(self) -> None:
        width = self.contentsRect().width() - 2 * self.margin()
        metrics = self.fontMetrics()
        self.setText("\n".join(wrap_lines(self._full_text, width, metrics.horizontalAdvance)))

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._fit()

    def changeEvent(self, event) -> None:
        super().changeEvent(event)
        if event.type() in (QEvent.FontChange, QEvent.StyleChange):
            self._fix_height()
            self._fit()
