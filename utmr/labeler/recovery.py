"""Recovery files (no Qt at import): the labels of a scan that has no labels file yet.

Until the user chooses a file with Save as, the labeller autosaves every change to the scan's
recovery file, so a crash or kill loses nothing. The files are ordinary truth points files
(:func:`utmr.points.save_points`, atomic) in ``<data folder>/labeller-recovery/``, one per scan,
named from the scan's name, image size and frame count and a digest of its full name and the
path it was read from (so two scans that share a name do not share a file). The data folder is ``$UTMR_DATA_DIR``
when set (tests point it into a temporary folder), else the user's data folder
(``QStandardPaths.GenericDataLocation``/utmr, e.g. ``~/.local/share/utmr``).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import time
from pathlib import Path

from utmr.errors import UtmrError
from utmr.points import PointsFile, check_matches_scan, load_points

DATA_DIR_ENV = "UTMR_DATA_DIR"
FOLDER = "labeller-recovery"
MAX_NAME_CHARS = 80
UNREADABLE_SUFFIX = ".unreadable"


def safe_name(name: str) -> str:
    """``name`` with every character but letters, digits and ``-_.`` replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "labels"


def data_folder() -> Path:
    """The per-user data folder of utmr (``$UTMR_DATA_DIR`` if set)."""
    value = os.environ.get(DATA_DIR_ENV)
    if value:
        return Path(value)
    from PyQt5.QtCore import QStandardPaths

    base = QStandardPaths.writableLocation(QStandardPaths.GenericDataLocation)
    return (Path(base) if base else Path.home() / ".local" / "share") / "utmr"


def recovery_path(scan, folder: str | os.PathLike | None = None) -> Path:
    """The recovery file of ``scan`` under ``folder`` (default :func:`data_folder`)."""
    width, height = (int(v) for v in scan.image_size)
    source = "" if getattr(scan, "path", None) is None else str(Path(scan.path).resolve())
    digest = hashlib.sha1(f"{scan.name}\n{source}".encode("utf-8")).hexdigest()[:10]
    key = f"{safe_name(str(scan.name))[:MAX_NAME_CHARS]}_{width}x{height}_{int(scan.n_frames)}f_{digest}"
    return Path(folder if folder is not None else data_folder()) / FOLDER / f"{key}.truth.json"


def load_recovery(path: str | os.PathLike, scan) -> PointsFile:
    """The labels in the recovery file ``path``, checked against ``scan``. Raises
    :class:`UtmrError` naming the file and the field if it is unreadable or for another scan."""
    points = load_points(path)
    check_matches_scan(points, scan, path)
    if points.scan != str(scan.name):
        raise UtmrError(f"{path}: scan: the file is for {points.scan!r}, not {str(scan.name)!r}")
    return points


def set_aside(path: str | os.PathLike) -> Path:
    """Rename an unreadable recovery file out of the way (kept for inspection, under a name of
    its own: an earlier one set aside is never replaced); the new name."""
    source = Path(path)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1000):
        target = source.with_name(f"{source.name}.{stamp}{f'-{n}' if n else ''}{UNREADABLE_SUFFIX}")
        if not target.exists():
            os.replace(source, target)
            return target
    raise UtmrError(f"{source}: cannot set it aside: too many unreadable copies beside it")


def discard(path: str | os.PathLike | None) -> None:
    """Delete the recovery file at ``path`` if there is one (if it cannot be deleted, it is
    offered again next time: nothing is lost)."""
    if path is not None:
        with contextlib.suppress(OSError):
            Path(path).unlink()
