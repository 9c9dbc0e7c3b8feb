"""What the workbench remembers between runs: folders, recent scans, the last preset, geometry.

A thin wrapper over :class:`QSettings` (organisation ``utmr``, application ``workbench``) so
every key is named in one place. Tests pass their own INI file (:meth:`Settings.at_file`) and
never touch the user's settings.
"""

from __future__ import annotations

from pathlib import Path

from PyQt5.QtCore import QByteArray, QSettings

MAX_RECENT = 8
FOLDER_KINDS = ("scan", "preset", "convert_source", "convert_output", "detections", "video")


class Settings:
    """Typed access to the workbench's :class:`QSettings`."""

    def __init__(self, qsettings: QSettings | None = None):
        self._q = qsettings if qsettings is not None else QSettings("utmr", "workbench")

    @classmethod
    def at_file(cls, path: str | Path) -> "Settings":
        """Settings kept in the INI file ``path`` (for tests and portable set-ups)."""
        return cls(QSettings(str(path), QSettings.IniFormat))

    def sync(self) -> None:
        self._q.sync()

    # -- folders -------------------------------------------------------------------------------

    def folder(self, kind: str) -> str:
        """The last folder used for ``kind`` (:data:`FOLDER_KINDS`), or the home folder."""
        remembered = self.remembered_folder(kind)
        return str(remembered) if remembered is not None else str(Path.home())

    def remembered_folder(self, kind: str) -> Path | None:
        """The last folder used for ``kind`` if one was remembered and still exists, else None."""
        _check_kind(kind)
        value = self._q.value(f"folders/{kind}", "", type=str)
        return Path(value) if value and Path(value).is_dir() else None

    def set_folder(self, kind: str, path: str | Path) -> None:
        """Remember ``path`` (a folder, or the folder of a file) for ``kind``."""
        _check_kind(kind)
        p = Path(path)
        self._q.setValue(f"folders/{kind}", str(p if p.is_dir() else p.parent))

    # -- recent scans --------------------------------------------------------------------------

    def recent_scans(self) -> list[str]:
        """Recently opened scans, newest first."""
        value = self._q.value("recent/scans", [], type=list)
        return [str(v) for v in value if v][:MAX_RECENT]

    def add_recent_scan(self, path: str | Path) -> list[str]:
        """Put ``path`` first in the recent scans (once) and keep at most :data:`MAX_RECENT`."""
        text = str(Path(path).resolve())
        recent = [text] + [p for p in self.recent_scans() if p != text]
        self._q.setValue("recent/scans", recent[:MAX_RECENT])
        return recent[:MAX_RECENT]

    def clear_recent_scans(self) -> None:
        self._q.setValue("recent/scans", [])

    # -- preset --------------------------------------------------------------------------------

    def last_preset(self) -> str | None:
        """The preset file last loaded or saved, if it still exists."""
        value = self._q.value("preset/last", "", type=str)
        return value if value and Path(value).is_file() else None

    def set_last_preset(self, path: str | Path) -> None:
        self._q.setValue("preset/last", str(Path(path).resolve()))

    # -- window --------------------------------------------------------------------------------

    def geometry(self) -> QByteArray | None:
        value = self._q.value("window/geometry")
        return value if isinstance(value, QByteArray) and not value.isEmpty() else None

    def set_geometry(self, geometry: QByteArray) -> None:
        self._q.setValue("window/geometry", geometry)

    def page(self) -> str:
        return self._q.value("window/page", "", type=str)

    def set_page(self, key: str) -> None:
        self._q.setValue("window/page", key)


def _check_kind(kind: str) -> None:
    if kind not in FOLDER_KINDS:
        raise KeyError(f"unknown folder kind {kind!r} (known: {', '.join(FOLDER_KINDS)})")
