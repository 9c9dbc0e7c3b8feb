"""The workbench's questions to the user, in one place so tests can answer them.

Pages call these through the module (``dialogs.confirm(...)``), and tests replace them with
``monkeypatch.setattr(dialogs, "confirm", ...)`` instead of clicking a modal box.
"""

from __future__ import annotations

import re
from pathlib import Path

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


def save_name(parent: QWidget | None, title: str, start: str, filters: str) -> tuple[str, str]:
    """The file dialog itself: ``(name as typed, chosen filter)``; it asks before replacing
    that exact name. Use :func:`save_file`."""
    return QFileDialog.getSaveFileName(parent, title, start, filters)


def save_file(parent: QWidget | None, title: str, start: str, filters: str) -> str | None:
    """A file name to write, ending in the chosen filter's suffix (``"Presets (*.json)"``:
    ``mine`` becomes ``mine.json``); replacing an existing file of that final name has been
    agreed to (None if not, or if the dialog was cancelled). A name ending in only the last part
    of a longer suffix gets the whole (``x.json`` -> ``x.mrk.json`` for ``*.mrk.json``)."""
    path, chosen = save_name(parent, title, start, filters)
    if not path:
        return None
    suffix = filter_suffix(chosen or filters)
    if suffix is None or path.lower().endswith(suffix.lower()):
        return path
    last = "." + suffix.rsplit(".", 1)[1]  # "x.json" for "*.mrk.json" becomes "x.mrk.json"
    path = (path[:-len(last)] if path.lower().endswith(last.lower()) else path) + suffix
    if Path(path).exists() and not confirm(parent, title, f"{path} already exists. Replace it?"):
        return None
    return path


def filter_suffix(filters: str) -> str | None:
    """The suffix of the first pattern of the first filter (``"Presets (*.json)"`` ->
    ``".json"``, ``"Slicer (*.mrk.json)"`` -> ``".mrk.json"``), None for ``*`` or none."""
    match = re.search(r"\(\s*\*(\.[^\s*?)]+)[\s)]", filters)
    return match.group(1) if match else None
