"""The workbench's questions to the user, in one place so tests can answer them.

Pages call these through the module (``dialogs.confirm(...)``), and tests replace them with
``monkeypatch.setattr(dialogs, "confirm", ...)`` instead of clicking a modal box.
"""

from __future__ import annotations

from PyQt5.QtWidgets import QFileDialog, QMessageBox, QWidget

SAVE, DISCARD, CANCEL = "save", "discard", "cancel"


def confirm(parent: QWidget | None, title: str, text: str) -> bool:
    """A yes/no question; True for yes (no is the default)."""
    answer = QMessageBox.question(parent, title, text, QMessageBox.Yes | QMessageBox.No, QMessageBox.No)
    return answer == QMessageBox.Yes


def save_discard_cancel(parent: QWidget | None, title: str, text: str) -> str:
    """Before losing unsaved changes: :data:`SAVE`, :data:`DISCARD` or :data:`CANCEL`."""
    answer = QMessageBox.warning(parent, title, text,
                                 QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel, QMessageBox.Save)
    return {QMessageBox.Save: SAVE, QMessageBox.Discard: DISCARD}.get(answer, CANCEL)


def error(parent: QWidget | None, title: str, text: str) -> None:
    QMessageBox.critical(parent, title, text)


def open_folder(parent: QWidget | None, title: str, start: str) -> str | None:
    path = QFileDialog.getExistingDirectory(parent, title, start)
    return path or None


def open_file(parent: QWidget | None, title: str, start: str, filters: str) -> str | None:
    path, _ = QFileDialog.getOpenFileName(parent, title, start, filters)
    return path or None


def save_file(parent: QWidget | None, title: str, start: str, filters: str) -> str | None:
    """A file name to write; the dialog itself asks before replacing an existing file."""
    path, _ = QFileDialog.getSaveFileName(parent, title, start, filters)
    return path or None
