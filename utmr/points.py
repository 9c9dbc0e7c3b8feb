"""Reading and writing ``utmr.points`` files (FORMATS.md, version 1): truth labels and detections.

This is the only module that parses or writes the JSON. A point is ``[x, y]`` in pixels of the
scan's native matrix (x = column, y = row, centre of the top-left pixel at ``(0.0, 0.0)``);
``image_size`` is ``(width, height)`` in pixels and ``pixel_spacing_mm`` is
``(row_spacing, col_spacing)`` in mm.

Loading validates everything this module knows and refuses a bad file with a
:class:`PointsFileError` that names the file and the field. Keys it does not know are kept in
``extra`` (top level and per frame) and written back unchanged, so other writers' additions
survive a load/save round trip. Writing is atomic (:mod:`utmr.atomic`) and refuses to replace an
existing file unless ``force``. A missing ``scan`` or frame ``source`` reads as ``""``; a
``"status"`` of ``null`` as no status.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from utmr.atomic import atomic_write_text, refuse_existing
from utmr.errors import UtmrError

FORMAT = "utmr.points"
VERSION = 1
KINDS = ("truth", "detections")
UNLABELLED = "unlabelled"

_TOP_KEYS = ("format", "version", "kind", "scan", "image_size", "pixel_spacing_mm", "frames")
_FRAME_KEYS = ("frame", "source", "points", "status")


class PointsFileError(UtmrError):
    """A points file (or in-memory document) that is not a valid ``utmr.points`` version 1."""


def _as_xy(points: Any) -> np.ndarray:
    array = np.asarray(points, dtype=np.float64)
    if array.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    return array


@dataclass(eq=False)
class FramePoints:
    """The points of one frame.

    ``points`` is a ``(k, 2)`` float64 array of ``[x, y]`` pixels. ``status`` is
    ``"unlabelled"`` for a truth frame nobody has looked at yet, else ``None``. ``extra`` holds
    the frame's other keys (``tip``, ``spline``, ``seconds``, ...), kept as parsed JSON values.
    """

    frame: int
    source: str
    points: np.ndarray
    status: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.points = _as_xy(self.points)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FramePoints):
            return NotImplemented
        return (
            self.frame == other.frame
            and self.source == other.source
            and self.status == other.status
            and self.points.shape == other.points.shape
            and bool(np.array_equal(self.points, other.points))
            and _json_equal(self.extra, other.extra)
        )

    @property
    def labelled(self) -> bool:
        """False only for a frame marked ``"unlabelled"``."""
        return self.status != UNLABELLED


@dataclass
class PointsFile:
    """A whole points file: one :class:`FramePoints` per frame of the scan, in frame order."""

    kind: str
    scan: str
    image_size: tuple[int, int]
    pixel_spacing_mm: tuple[float, float]
    frames: list[FramePoints]
    extra: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def _json_equal(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True, default=_json_default) == json.dumps(
        b, sort_keys=True, default=_json_default
    )


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (tuple, set)):
        return list(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


# ---------------------------------------------------------------------------------------------
# Validation


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _fail(source: str, where: str, problem: str) -> PointsFileError:
    return PointsFileError(f"{source}: {where}: {problem}")


def _brief(value: Any) -> str:
    text = json.dumps(value, default=_json_default) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _parse_points(value: Any, source: str, where: str) -> np.ndarray:
    if not isinstance(value, list):
        raise _fail(source, where, f"expected a list of [x, y] numbers, found {_brief(value)}")
    for j, item in enumerate(value):
        if not (isinstance(item, list) and len(item) == 2 and all(_is_number(v) for v in item)):
            raise _fail(source, f"{where}[{j}]", f"expected [x, y] numbers, found {_brief(item)}")
    if not value:
        return np.zeros((0, 2), dtype=np.float64)
    return np.array(value, dtype=np.float64)


def _check_inside(points: np.ndarray, size: tuple[int, int], source: str, where: str) -> None:
    """Refuse a point off the ``size`` (width, height) image: x must lie within -1 .. width and
    y within -1 .. height (the pixels' area, -0.5 .. width - 0.5, grown by half a pixel)."""
    width, height = size
    outside = ~((points[:, 0] >= -1.0) & (points[:, 0] <= width) & (points[:, 1] >= -1.0) & (points[:, 1] <= height))
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        raise _fail(source, f"{where}[{j}]", f"[{points[j, 0]:g}, {points[j, 1]:g}] lies outside the {width} x "
                    f"{height} image (x must lie within -1 .. {width}, y within -1 .. {height})")


def _parse_frame(doc: Any, index: int, kind: str, source: str, size: tuple[int, int]) -> FramePoints:
    where = f"frames[{index}]"
    if not isinstance(doc, dict):
        raise _fail(source, where, f"expected an object, found {_brief(doc)}")
    if "frame" not in doc:
        raise _fail(source, f"{where}.frame", "missing")
    if not _is_int(doc["frame"]) or doc["frame"] != index:
        raise _fail(
            source,
            f"{where}.frame",
            f"expected {index} (frames must be listed in order 0..n-1), found {_brief(doc['frame'])}",
        )
    frame_source = doc.get("source", "")
    if not isinstance(frame_source, str):
        raise _fail(source, f"{where}.source", f"expected a string, found {_brief(frame_source)}")
    if "points" not in doc:
        raise _fail(source, f"{where}.points", "missing")
    points = _parse_points(doc["points"], source, f"{where}.points")
    _check_inside(points, size, source, f"{where}.points")
    status = doc.get("status")
    if status is not None:
        if status != UNLABELLED:
            raise _fail(
                source, f"{where}.status", f"expected {UNLABELLED!r} or no status, found {_brief(status)}"
            )
        if kind != "truth":
            raise _fail(source, f"{where}.status", f"{UNLABELLED!r} is only allowed in a truth file")
    extra = {k: v for k, v in doc.items() if k not in _FRAME_KEYS}
    return FramePoints(frame=index, source=frame_source, points=points, status=status, extra=extra)


def points_from_dict(doc: Any, source: str = "<memory>") -> PointsFile:
    """Validate a parsed JSON document and build a :class:`PointsFile`.

    ``source`` names the document in error messages (normally the file's path).
    Raises :class:`PointsFileError` naming ``source`` and the field at fault.
    """
    if not isinstance(doc, dict):
        raise PointsFileError(f"{source}: expected a JSON object at the top level, found {_brief(doc)}")
    if "format" not in doc:
        raise _fail(source, "format", f"missing; not a {FORMAT} file")
    if doc["format"] != FORMAT:
        raise _fail(source, "format", f"expected {FORMAT!r}, found {_brief(doc['format'])}")
    version = doc.get("version")
    if not _is_int(version) or version != VERSION:
        raise _fail(
            source, "version", f"unknown version {_brief(version)} (this utmr reads version {VERSION})"
        )
    kind = doc.get("kind")
    if kind not in KINDS:
        raise _fail(source, "kind", f"expected 'truth' or 'detections', found {_brief(kind)}")
    scan = doc.get("scan", "")
    if not isinstance(scan, str):
        raise _fail(source, "scan", f"expected a string, found {_brief(scan)}")
    size = doc.get("image_size")
    if not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) and v > 0 for v in size)):
        raise _fail(source, "image_size", f"expected [width, height] positive integers, found {_brief(size)}")
    spacing = doc.get("pixel_spacing_mm")
    if not (
        isinstance(spacing, list) and len(spacing) == 2 and all(_is_number(v) and v > 0 for v in spacing)
    ):
        raise _fail(
            source, "pixel_spacing_mm", f"expected [row, col] positive numbers in mm, found {_brief(spacing)}"
        )
    frames_doc = doc.get("frames")
    if not isinstance(frames_doc, list):
        raise _fail(source, "frames", f"expected a list of frames, found {_brief(frames_doc)}")
    frames = [_parse_frame(f, i, kind, source, (size[0], size[1])) for i, f in enumerate(frames_doc)]
    extra = {k: v for k, v in doc.items() if k not in _TOP_KEYS}
    return PointsFile(
        kind=kind,
        scan=scan,
        image_size=(size[0], size[1]),
        pixel_spacing_mm=(float(spacing[0]), float(spacing[1])),
        frames=frames,
        extra=extra,
    )


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON")


def load_points(path: str | os.PathLike) -> PointsFile:
    """Read and validate a points file. Raises :class:`PointsFileError` naming the file and field."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise PointsFileError(f"{p}: no such file") from None
    except UnicodeDecodeError as error:
        raise PointsFileError(f"{p}: not valid JSON (not UTF-8 text: {error.reason})") from None
    except OSError as error:
        raise PointsFileError(f"{p}: cannot read: {error.strerror or error}") from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as error:
        raise PointsFileError(
            f"{p}: not valid JSON (line {error.lineno} column {error.colno}: {error.msg})"
        ) from None
    except ValueError as error:
        raise PointsFileError(f"{p}: not valid JSON ({error})") from None
    return points_from_dict(doc, source=str(p))


# ---------------------------------------------------------------------------------------------
# Writing


def _frame_to_dict(frame: FramePoints) -> dict:
    doc: dict[str, Any] = {
        "frame": int(frame.frame),
        "source": frame.source,
        "points": _as_xy(frame.points).tolist(),
    }
    if frame.status is not None:
        doc["status"] = frame.status
    for key, value in frame.extra.items():
        if key not in doc and key not in _FRAME_KEYS:
            doc[key] = value
    return doc


def points_to_dict(points: PointsFile) -> dict:
    """The JSON document of ``points`` (known keys first, then the ``extra`` keys)."""
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "kind": points.kind,
        "scan": points.scan,
        "image_size": [int(v) for v in points.image_size],
        "pixel_spacing_mm": [float(v) for v in points.pixel_spacing_mm],
        "frames": [_frame_to_dict(f) for f in points.frames],
    }
    for key, value in points.extra.items():
        if key not in _TOP_KEYS:
            doc[key] = value
    return doc


def _non_finite_path(value: Any, where: str) -> str | None:
    if isinstance(value, float) and not math.isfinite(value):
        return where
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, dict):
        for key, item in value.items():
            found = _non_finite_path(item, f"{where}.{key}" if where else str(key))
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for j, item in enumerate(value):
            found = _non_finite_path(item, f"{where}[{j}]")
            if found:
                return found
    elif isinstance(value, np.floating) and not np.isfinite(value):
        return where
    return None


def save_points(points: PointsFile, path: str | os.PathLike, *, force: bool = False) -> Path:
    """Validate ``points`` and write it to ``path`` atomically; returns the path.

    Refuses an existing file unless ``force``. Refuses a document that would not load back
    (including NaN or infinity anywhere, which JSON cannot hold: use ``null``).
    """
    p = Path(path)
    refuse_existing(p, force)
    doc = points_to_dict(points)
    bad = _non_finite_path(doc, "")
    if bad:
        raise PointsFileError(f"{p}: {bad}: NaN or infinity cannot be written to JSON (use null)")
    try:
        text = json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False, default=_json_default)
    except TypeError as error:
        raise PointsFileError(f"{p}: cannot be written as JSON: {error}") from None
    points_from_dict(json.loads(text), source=str(p))
    return atomic_write_text(p, text + "\n")


# ---------------------------------------------------------------------------------------------
# Scans


def empty_points_for_scan(scan: Any, kind: str) -> PointsFile:
    """A points file with one empty frame per frame of ``scan`` (a :class:`utmr.scan.Scan`).

    Truth frames start as ``"unlabelled"``; detection frames have no status.
    """
    if kind not in KINDS:
        raise PointsFileError(f"kind: expected 'truth' or 'detections', found {kind!r}")
    sources = list(scan.sources)
    n = int(scan.n_frames)
    status = UNLABELLED if kind == "truth" else None
    frames = [
        FramePoints(
            frame=i,
            source=str(sources[i]) if i < len(sources) else "",
            points=np.zeros((0, 2)),
            status=status,
        )
        for i in range(n)
    ]
    width, height = scan.image_size
    row, col = scan.pixel_spacing_mm
    return PointsFile(
        kind=kind,
        scan=str(scan.name),
        image_size=(int(width), int(height)),
        pixel_spacing_mm=(float(row), float(col)),
        frames=frames,
    )


def spacing_equal(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """True if two ``(row, col)`` spacings in mm agree to 1e-6 relative."""
    return all(math.isclose(float(x), float(y), rel_tol=1e-6, abs_tol=1e-9) for x, y in zip(a, b))


def check_matches_scan(points: PointsFile, scan: Any, path: str | os.PathLike | None = None) -> None:
    """Raise :class:`PointsFileError` if ``points`` does not fit ``scan``.

    Compares image size (width, height), pixel spacing (mm) and frame count, and names every
    mismatch in one message, starting with ``path`` (or the points' scan name).
    """
    problems = []
    width, height = (int(v) for v in scan.image_size)
    if tuple(int(v) for v in points.image_size) != (width, height):
        problems.append(
            f"image_size {list(points.image_size)} but the scan is [{width}, {height}]"
        )
    scan_spacing = tuple(float(v) for v in scan.pixel_spacing_mm)
    if not spacing_equal(points.pixel_spacing_mm, scan_spacing):
        problems.append(
            f"pixel_spacing_mm {list(points.pixel_spacing_mm)} but the scan has {list(scan_spacing)}"
        )
    if points.n_frames != int(scan.n_frames):
        problems.append(f"{points.n_frames} frames but the scan has {int(scan.n_frames)}")
    if problems:
        name = str(path) if path is not None else f"points for {points.scan!r}"
        raise PointsFileError(
            f"{name}: does not match scan {getattr(scan, 'name', '?')!r}: " + "; ".join(problems)
        )
