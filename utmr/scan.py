"""Reading scans: the one way any part of utmr gets frames, pixel spacing, times and header facts.

:func:`read_scan` reads a folder of single-frame DICOM files (with or without extensions), one
multi-frame DICOM file (classic or enhanced MR), or a folder of PNG frames, and returns a
:class:`Scan`. Frames are float32 in rescaled units (stored value x ``RescaleSlope`` +
``RescaleIntercept``); the stored integers are kept in ``Scan.raw`` for lossless export.
Compressed transfer syntaxes are decoded by pydicom through the pylibjpeg plugins.

Frame order (FORMATS.md): ``InstanceNumber``, then ``AcquisitionTime``, then file name; a
multi-frame file keeps its own order; PNG folders use natural file-name order.
Pixel spacing is ``(row spacing, column spacing)`` in mm, as DICOM ``PixelSpacing``.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from utmr.errors import UtmrError

PNG_SUFFIXES = (".png",)
DICOM_SUFFIXES = ("", ".dcm", ".dicom", ".ima")
MANIFEST_NAME = "manifest.json"
# Files utmr itself writes beside frames (conversion manifest, phantom truth): not reported as skipped.
COMPANION_NAMES = (MANIFEST_NAME, "truth.json")


class ScanError(UtmrError):
    """A scan that cannot be read: the message names the file and the problem."""


@dataclass(frozen=True)
class Window:
    """A display window in rescaled units: values ``center -/+ width/2`` map to 0 and 255."""

    center: float
    width: float

    @property
    def low(self) -> float:
        return self.center - self.width / 2.0

    @property
    def high(self) -> float:
        return self.center + self.width / 2.0

    def apply(self, image: np.ndarray) -> np.ndarray:
        """Map ``image`` linearly to uint8 through this window, saturating outside it."""
        width = max(float(self.width), 1e-6)
        scale = 255.0 / width
        out = (np.asarray(image, dtype=np.float32) - np.float32(self.low)) * np.float32(scale)
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)

    @classmethod
    def from_percentiles(cls, frames: np.ndarray, low: float = 0.5, high: float = 99.5) -> "Window":
        """A robust window spanning the ``low``..``high`` percentiles of all frames."""
        sample = np.asarray(frames, dtype=np.float32).ravel()[:: max(1, np.asarray(frames).size // 2_000_000)]
        lo, hi = np.percentile(sample, [low, high])
        if hi <= lo:
            hi = lo + 1.0
        return cls(center=float((lo + hi) / 2.0), width=float(hi - lo))


@dataclass(frozen=True)
class FrameGeometry:
    """Where a frame lies in the patient: LPS millimetres, as the DICOM attributes of that name."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class SeriesInfo:
    """One series found in a folder: enough for a person to choose it."""

    uid: str
    description: str
    n_frames: int
    rows: int
    cols: int
    number: int | None = None

    def label(self) -> str:
        number = f"#{self.number} " if self.number is not None else ""
        return f"{number}'{self.description}' ({self.n_frames} frames, {self.cols} x {self.rows}) uid {self.uid}"


@dataclass
class Scan:
    """A scan in memory. Frames are ``(n, rows, cols)`` float32 in rescaled units."""

    frames: np.ndarray
    pixel_spacing_mm: tuple[float, float]
    frame_times_s: np.ndarray
    sources: list[str]
    name: str
    window: Window
    header: dict[str, Any] = field(default_factory=dict)
    raw: np.ndarray | None = None
    rescale: tuple[float, float] = (1.0, 0.0)
    geometry: list[FrameGeometry] | None = None
    skipped: list[tuple[str, str]] = field(default_factory=list)
    lost: list[tuple[str, str]] = field(default_factory=list)
    path: Path | None = None

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of one frame."""
        return int(self.frames.shape[1]), int(self.frames.shape[2])

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels, as points files record it."""
        return int(self.frames.shape[2]), int(self.frames.shape[1])

    @property
    def frame_interval_s(self) -> float | None:
        """Median time between consecutive frames in seconds, or None when times are unknown."""
        times = np.asarray(self.frame_times_s, dtype=float)
        if times.size < 2 or not np.all(np.isfinite(times)):
            return None
        diffs = np.diff(times)
        diffs = diffs[diffs > 0]
        return float(np.median(diffs)) if diffs.size else None

    @property
    def frame_rate_hz(self) -> float | None:
        interval = self.frame_interval_s
        return 1.0 / interval if interval else None

    def display(self, index: int, window: Window | None = None) -> np.ndarray:
        """Frame ``index`` as uint8 ``(rows, cols)`` through ``window`` (default: the series window)."""
        return (window or self.window).apply(self.frames[index])

    def with_window(self, window: Window) -> "Scan":
        """The same scan with another series window (the user's override)."""
        return replace(self, window=window)

    @classmethod
    def from_arrays(
        cls,
        frames: np.ndarray,
        *,
        pixel_spacing_mm: Sequence[float] = (1.0, 1.0),
        frame_interval_s: float | None = None,
        name: str = "arrays",
        header: dict[str, Any] | None = None,
        sources: list[str] | None = None,
        raw: np.ndarray | None = None,
        rescale: tuple[float, float] = (1.0, 0.0),
        window: Window | None = None,
        geometry: list[FrameGeometry] | None = None,
        frame_times_s: np.ndarray | None = None,
    ) -> "Scan":
        """A scan from arrays already in memory (the phantom, tests). ``frames`` is ``(n, rows, cols)``
        or one ``(rows, cols)`` frame, in rescaled units."""
        data = np.asarray(frames, dtype=np.float32)
        if data.ndim == 2:
            data = data[None]
        if data.ndim != 3 or data.shape[0] == 0:
            raise ScanError(f"{name}: frames must be (n, rows, cols) with n >= 1, got shape {data.shape}")
        n = data.shape[0]
        if frame_times_s is None:
            frame_times_s = (
                np.arange(n, dtype=float) * frame_interval_s if frame_interval_s else np.full(n, np.nan)
            )
        spacing = (float(pixel_spacing_mm[0]), float(pixel_spacing_mm[1]))
        scan = cls(
            frames=data,
            pixel_spacing_mm=spacing,
            frame_times_s=np.asarray(frame_times_s, dtype=float),
            sources=list(sources) if sources is not None else [f"{name}#{i}" for i in range(n)],
            name=name,
            window=window or Window.from_percentiles(data),
            header=dict(header or {}),
            raw=raw,
            rescale=rescale,
            geometry=geometry,
        )
        scan.header = {**_summary_defaults(scan), **scan.header}
        return scan


# ---------------------------------------------------------------------------------------------
# Public entry points


def read_scan(
    path: str | Path,
    series: str | int | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
    skip_bad_frames: bool = False,
) -> Scan:
    """Read a DICOM folder, a multi-frame DICOM file or a PNG folder into a :class:`Scan`.

    ``series`` picks one series of a folder holding several: its 0-based index in
    :func:`list_series`, its SeriesNumber as text (``"#3"``), its SeriesInstanceUID, or its
    description. ``progress(done, total)`` is called while files are read.

    Non-DICOM files in a DICOM folder are skipped and listed in ``Scan.skipped``. A frame file
    that cannot be decoded, has no pixel data or has another size raises :class:`ScanError`
    naming it, unless ``skip_bad_frames``: then it is left out and listed in ``Scan.lost``.
    """
    p = Path(path)
    if not p.exists():
        raise ScanError(f"{p}: no such file or folder")
    if p.is_file():
        if p.suffix.lower() in PNG_SUFFIXES:
            raise ScanError(f"{p}: a single PNG is not a scan; give the folder of PNG frames")
        return _read_dicom_file(p)
    files = _folder_files(p)
    if not files:
        raise ScanError(f"{p}: folder is empty (no frames to read)")
    pngs = [f for f in files if f.suffix.lower() in PNG_SUFFIXES]
    if pngs and not any(f.suffix.lower() in DICOM_SUFFIXES for f in files):
        scan = _read_png_folder(p, pngs)
        scan.skipped = [(f.name, "not a PNG frame") for f in files if f not in pngs and f.name not in COMPANION_NAMES]
        return scan
    return _read_dicom_folder(p, files, series, progress, skip_bad_frames)


def list_series(path: str | Path) -> list[SeriesInfo]:
    """The DICOM series in a folder (headers only), in SeriesNumber order."""
    p = Path(path)
    files = _folder_files(p) if p.is_dir() else [p]
    headers, _ = _read_headers(files, stop_before_pixels=True)
    return [info for info, _ in _group_series(headers)]


# ---------------------------------------------------------------------------------------------
# DICOM


def _pydicom():
    import pydicom

    return pydicom


def _folder_files(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.is_file() and not f.name.startswith("."))


def _read_headers(files: list[Path], *, stop_before_pixels: bool, progress=None):
    """Datasets of the DICOM files among ``files``; the others are returned as skipped."""
    pydicom = _pydicom()
    datasets, skipped = [], []
    for done, f in enumerate(files, 1):
        if f.name in COMPANION_NAMES:
            continue
        if f.suffix.lower() in PNG_SUFFIXES:
            skipped.append((f.name, "not DICOM (PNG or manifest in a DICOM folder)"))
            continue
        try:
            ds = pydicom.dcmread(f, stop_before_pixels=stop_before_pixels)
        except pydicom.errors.InvalidDicomError:
            skipped.append((f.name, "not a DICOM file"))
            continue
        except Exception as error:  # pydicom raises many types on damaged files
            raise ScanError(f"{f}: cannot be read as DICOM ({type(error).__name__}: {error})") from error
        if str(getattr(ds.file_meta, "MediaStorageSOPClassUID", "")) == "1.2.840.10008.1.3.10" or "DirectoryRecordSequence" in ds:
            skipped.append((f.name, "DICOMDIR (a directory, not an image)"))
            continue
        datasets.append((f, ds))
        if progress:
            progress(done, len(files))
    return datasets, skipped


def _group_series(datasets):
    groups: dict[str, list] = {}
    for f, ds in datasets:
        groups.setdefault(str(ds.get("SeriesInstanceUID", "unknown")), []).append((f, ds))
    infos = []
    for uid, members in groups.items():
        first = members[0][1]
        n = sum(int(ds.get("NumberOfFrames", 1) or 1) for _, ds in members)
        number = first.get("SeriesNumber")
        infos.append(
            (
                SeriesInfo(
                    uid=uid,
                    description=str(first.get("SeriesDescription", "") or first.get("ProtocolName", "")),
                    n_frames=n,
                    rows=int(first.get("Rows", 0) or 0),
                    cols=int(first.get("Columns", 0) or 0),
                    number=int(number) if number not in (None, "") else None,
                ),
                members,
            )
        )
    infos.sort(key=lambda item: (item[0].number is None, item[0].number or 0, item[0].uid))
    return infos


def _choose_series(folder: Path, groups, series):
    if len(groups) == 1 and series is None:
        return groups[0]
    listing = "; ".join(f"[{i}] {info.label()}" for i, (info, _) in enumerate(groups))
    if series is None:
        raise ScanError(f"{folder}: holds {len(groups)} series, choose one with --series: {listing}")
    for i, (info, members) in enumerate(groups):
        if series in (i, str(i), info.uid, info.description) or (
            info.number is not None and str(series) == f"#{info.number}"
        ):
            return info, members
    raise ScanError(f"{folder}: no series matches {series!r}; found {listing}")


def _parse_time(value) -> float:
    """DICOM TM ``HHMMSS.ffffff`` to seconds since midnight; NaN when absent or malformed."""
    text = str(value or "").strip()
    match = re.fullmatch(r"(\d{2})(\d{2})?(\d{2})?(\.\d+)?", text)
    if not match:
        return math.nan
    hours, minutes, seconds, fraction = match.groups()
    return int(hours) * 3600 + int(minutes or 0) * 60 + int(seconds or 0) + float(fraction or 0.0)


def _parse_datetime(value) -> float:
    """DICOM DT ``YYYYMMDDHHMMSS.ffffff`` to seconds within the day (date ignored); NaN if absent."""
    text = str(value or "").strip()
    return _parse_time(text[8:].split("+")[0].split("-")[0]) if len(text) >= 10 else math.nan


def _relative_times(times: list[float]) -> np.ndarray:
    out = np.asarray(times, dtype=float)
    if out.size == 0 or not np.all(np.isfinite(out)):
        return np.full(out.size, np.nan)
    out = np.unwrap(out, period=86400.0)  # a series recorded across midnight
    return out - out[0]


def _pixels(f: Path, ds, label: str) -> np.ndarray:
    if "PixelData" not in ds and "FloatPixelData" not in ds and "DoubleFloatPixelData" not in ds:
        raise ScanError(f"{label}: has no pixel data")
    try:
        pixels = ds.pixel_array
    except Exception as error:
        raise ScanError(
            f"{label}: pixel data cannot be decoded ({type(error).__name__}: {error}); "
            "the file may be truncated or use an unsupported compression"
        ) from error
    photometric = str(ds.get("PhotometricInterpretation", "MONOCHROME2"))
    samples = int(ds.get("SamplesPerPixel", 1) or 1)
    if samples == 3:
        if photometric.startswith("YBR"):
            from pydicom.pixels import convert_color_space

            pixels = convert_color_space(pixels, photometric, "RGB")
        pixels = pixels.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    elif photometric == "MONOCHROME1":
        pixels = pixels.max() - pixels
    return pixels


NO_SPACING_WARNING = "no PixelSpacing in the header: 1 mm x 1 mm assumed, distances in mm are nominal"


def _spacing(ds) -> tuple[float, float] | None:
    """``(row, col)`` spacing in mm from the header (plain or functional groups), or None."""
    for source in (
        ds,
        *(_first(ds, "SharedFunctionalGroupsSequence", "PixelMeasuresSequence"),),
        *(_first(ds, "PerFrameFunctionalGroupsSequence", "PixelMeasuresSequence"),),
    ):
        if source is not None and source.get("PixelSpacing"):
            row, col = (float(v) for v in source.PixelSpacing)
            return row, col
    if ds.get("ImagerPixelSpacing"):
        row, col = (float(v) for v in ds.ImagerPixelSpacing)
        return row, col
    return None


def _first(ds, *path):
    """The first item down a path of sequences (e.g. shared functional groups), or None."""
    node = ds
    for keyword in path:
        seq = node.get(keyword) if node is not None else None
        if not seq:
            return None
        node = seq[0]
    return node


def _rescale(ds) -> tuple[float, float]:
    source = ds if "RescaleSlope" in ds else _first(ds, "SharedFunctionalGroupsSequence", "PixelValueTransformationSequence")
    if source is None:
        source = _first(ds, "PerFrameFunctionalGroupsSequence", "PixelValueTransformationSequence")
    if source is None:
        return 1.0, 0.0
    return float(source.get("RescaleSlope", 1.0) or 1.0), float(source.get("RescaleIntercept", 0.0) or 0.0)


def _window_from(datasets) -> Window | None:
    centers, widths = [], []
    for ds in datasets:
        source = ds if "WindowCenter" in ds else _first(ds, "SharedFunctionalGroupsSequence", "FrameVOILUTSequence")
        if source is None or "WindowCenter" not in source or "WindowWidth" not in source:
            continue
        center, width = source.WindowCenter, source.WindowWidth
        center = center[0] if isinstance(center, Sequence) and not isinstance(center, str) else center
        width = width[0] if isinstance(width, Sequence) and not isinstance(width, str) else width
        if float(width) > 0:
            centers.append(float(center))
            widths.append(float(width))
    if not centers:
        return None
    return Window(center=float(np.median(centers)), width=float(np.median(widths)))


def _geometry(ds) -> FrameGeometry | None:
    if ds.get("ImagePositionPatient") and ds.get("ImageOrientationPatient"):
        return FrameGeometry(
            tuple(float(v) for v in ds.ImagePositionPatient), tuple(float(v) for v in ds.ImageOrientationPatient)
        )
    return None


def _header_summary(ds, n_frames: int, spacing, shape, times: np.ndarray) -> dict[str, Any]:
    """The scan parameters a user checks before tuning (the table of ``utmr header``).

    ``spacing`` None means the header has none: 1 mm is assumed and a warning recorded.
    """
    warnings = [] if spacing is not None else [NO_SPACING_WARNING]
    spacing = spacing or (1.0, 1.0)
    mr = _first(ds, "SharedFunctionalGroupsSequence", "MRTimingAndRelatedParametersSequence")

    def pick(keyword, *fallbacks):
        for node in (ds, *fallbacks):
            if node is not None and node.get(keyword) not in (None, ""):
                return node.get(keyword)
        return None

    def number(value):
        return None if value is None else float(value)

    sequence = " ".join(
        str(v)
        for v in (pick("SequenceName"), pick("PulseSequenceName"), pick("ScanningSequence"), pick("SequenceVariant"))
        if v not in (None, "")
    )
    intervals = np.diff(times) if np.all(np.isfinite(times)) and times.size > 1 else np.array([])
    intervals = intervals[intervals > 0]
    rows, cols = shape
    return {
        "manufacturer": str(pick("Manufacturer") or ""),
        "model": str(pick("ManufacturerModelName") or ""),
        "field_strength_t": number(pick("MagneticFieldStrength")),
        "modality": str(pick("Modality") or ""),
        "series_description": str(pick("SeriesDescription") or pick("ProtocolName") or ""),
        "sequence": sequence,
        "slice_thickness_mm": number(pick("SliceThickness", _first(ds, "SharedFunctionalGroupsSequence", "PixelMeasuresSequence"))),
        "repetition_time_ms": number(pick("RepetitionTime", mr)),
        "echo_time_ms": number(pick("EchoTime", _first(ds, "PerFrameFunctionalGroupsSequence", "MREchoSequence"))),
        "flip_angle_deg": number(pick("FlipAngle", mr)),
        "pixel_spacing_mm": [spacing[0], spacing[1]],
        "matrix": [rows, cols],
        "field_of_view_mm": [round(rows * spacing[0], 3), round(cols * spacing[1], 3)],
        "n_frames": n_frames,
        "frame_interval_s": float(np.median(intervals)) if intervals.size else None,
        "bits_stored": int(pick("BitsStored")) if pick("BitsStored") is not None else None,
        "transfer_syntax": str(getattr(getattr(ds, "file_meta", None), "TransferSyntaxUID", "") or ""),
        "warnings": warnings,
    }


def _summary_defaults(scan: Scan) -> dict[str, Any]:
    rows, cols = scan.shape
    return {
        "manufacturer": "",
        "model": "",
        "field_strength_t": None,
        "modality": "",
        "series_description": scan.name,
        "sequence": "",
        "slice_thickness_mm": None,
        "repetition_time_ms": None,
        "echo_time_ms": None,
        "flip_angle_deg": None,
        "pixel_spacing_mm": list(scan.pixel_spacing_mm),
        "matrix": [rows, cols],
        "field_of_view_mm": [round(rows * scan.pixel_spacing_mm[0], 3), round(cols * scan.pixel_spacing_mm[1], 3)],
        "n_frames": scan.n_frames,
        "frame_interval_s": scan.frame_interval_s,
        "bits_stored": None,
        "transfer_syntax": "",
        "warnings": [],
    }


def _read_dicom_folder(folder: Path, files: list[Path], series, progress, skip_bad_frames: bool) -> Scan:
    datasets, skipped = _read_headers(files, stop_before_pixels=False, progress=progress)
    if not datasets:
        kinds = "; ".join(f"{name}: {why}" for name, why in skipped[:5])
        raise ScanError(f"{folder}: no DICOM image files found ({kinds})")
    info, members = _choose_series(folder, _group_series(datasets), series)
    if len(members) == 1 and int(members[0][1].get("NumberOfFrames", 1) or 1) > 1:
        scan = _read_dicom_file(members[0][0], members[0][1])
        scan.skipped = skipped
        return scan

    def order(item):
        f, ds = item
        instance = ds.get("InstanceNumber")
        time = _parse_time(ds.get("AcquisitionTime"))
        return (
            instance is None,
            int(instance) if instance not in (None, "") else 0,
            math.isnan(time),
            0.0 if math.isnan(time) else time,
            f.name,
        )

    members = sorted(members, key=order)
    first = members[0][1]
    spacing = _spacing(first)
    decoded, lost = [], []
    for f, ds in members:
        try:
            if int(ds.get("NumberOfFrames", 1) or 1) > 1:
                raise ScanError(f"{f}: a multi-frame file inside a series of single frames; read it on its own")
            decoded.append((f, ds, _pixels(f, ds, str(f))))
        except ScanError as error:
            if not skip_bad_frames:
                raise
            lost.append((f.name, str(error)))
    if not decoded:
        raise ScanError(f"{folder}: no frame could be read ({lost[0][1]})")
    shapes = [pixels.shape for _, _, pixels in decoded]
    size = shapes[0] if not skip_bad_frames else max(set(shapes), key=shapes.count)
    reference = next(f for (f, _, _), shape in zip(decoded, shapes) if shape == size)
    raws, slopes, intercepts, times, geometry, kept = [], [], [], [], [], []
    for f, ds, pixels in decoded:
        if pixels.shape != size:
            message = (
                f"{f}: frame is {pixels.shape[-1]} x {pixels.shape[0]} but {reference.name} is "
                f"{size[-1]} x {size[0]}; frames of one scan must have one size"
            )
            if not skip_bad_frames:
                raise ScanError(message)
            lost.append((f.name, message))
            continue
        kept.append((f, ds))
        raws.append(pixels)
        slope, intercept = _rescale(ds)
        slopes.append(slope)
        intercepts.append(intercept)
        times.append(_parse_time(ds.get("AcquisitionTime") or ds.get("ContentTime")))
        geometry.append(_geometry(ds))
    members = kept
    raw = np.stack(raws)
    slope_arr = np.asarray(slopes, dtype=np.float32)[:, None, None]
    intercept_arr = np.asarray(intercepts, dtype=np.float32)[:, None, None]
    frames = raw.astype(np.float32) * slope_arr + intercept_arr
    frame_times = _relative_times(times)
    window = _window_from([ds for _, ds in members]) or Window.from_percentiles(frames)
    header = _header_summary(first, len(members), spacing, raw.shape[1:], frame_times)
    header["series_uid"] = info.uid
    if len(set(slopes)) > 1 or len(set(intercepts)) > 1:
        header["rescale_varies"] = True
    return Scan(
        frames=frames,
        pixel_spacing_mm=spacing or (1.0, 1.0),
        frame_times_s=frame_times,
        sources=[f.name for f, _ in members],
        name=f"{folder.name}:{info.description}" if info.description else folder.name,
        window=window,
        header=header,
        raw=raw if np.issubdtype(raw.dtype, np.integer) else None,
        rescale=(slopes[0], intercepts[0]),
        geometry=geometry if all(g is not None for g in geometry) else None,
        skipped=skipped,
        lost=lost,
        path=folder,
    )


def _read_dicom_file(path: Path, ds=None) -> Scan:
    pydicom = _pydicom()
    if ds is None:
        try:
            ds = pydicom.dcmread(path)
        except pydicom.errors.InvalidDicomError as error:
            raise ScanError(f"{path}: not a DICOM file") from error
        except Exception as error:
            raise ScanError(f"{path}: cannot be read as DICOM ({type(error).__name__}: {error})") from error
    pixels = _pixels(path, ds, str(path))
    n = int(ds.get("NumberOfFrames", 1) or 1)
    samples = int(ds.get("SamplesPerPixel", 1) or 1)
    if n == 1 and pixels.ndim == 2:
        pixels = pixels[None]
    if pixels.ndim != 3:
        raise ScanError(f"{path}: unexpected pixel array shape {pixels.shape} (samples per pixel {samples})")
    spacing = _spacing(ds)
    per_frame = ds.get("PerFrameFunctionalGroupsSequence") or []
    slope, intercept = _rescale(ds)
    slopes = np.full(pixels.shape[0], slope, dtype=np.float32)
    intercepts = np.full(pixels.shape[0], intercept, dtype=np.float32)
    times, geometry = [], []
    for i in range(pixels.shape[0]):
        item = per_frame[i] if i < len(per_frame) else None
        transform = _first(item, "PixelValueTransformationSequence") if item is not None else None
        if transform is not None and "RescaleSlope" in transform:
            slopes[i] = float(transform.RescaleSlope)
            intercepts[i] = float(transform.get("RescaleIntercept", 0.0))
        content = _first(item, "FrameContentSequence") if item is not None else None
        times.append(
            _parse_datetime(content.get("FrameAcquisitionDateTime") or content.get("FrameReferenceDateTime"))
            if content is not None
            else math.nan
        )
        position = _first(item, "PlanePositionSequence") if item is not None else None
        orientation = _first(item, "PlaneOrientationSequence") if item is not None else None
        orientation = orientation or _first(ds, "SharedFunctionalGroupsSequence", "PlaneOrientationSequence")
        if position is not None and orientation is not None:
            geometry.append(
                FrameGeometry(
                    tuple(float(v) for v in position.ImagePositionPatient),
                    tuple(float(v) for v in orientation.ImageOrientationPatient),
                )
            )
        else:
            geometry.append(_geometry(ds))
    frame_times = _relative_times(times)
    if not np.all(np.isfinite(frame_times)) and ds.get("FrameTime"):
        frame_times = np.arange(pixels.shape[0]) * float(ds.FrameTime) / 1000.0
    frames = pixels.astype(np.float32) * slopes[:, None, None] + intercepts[:, None, None]
    header = _header_summary(ds, pixels.shape[0], spacing, pixels.shape[1:], frame_times)
    header["series_uid"] = str(ds.get("SeriesInstanceUID", ""))
    return Scan(
        frames=frames,
        pixel_spacing_mm=spacing or (1.0, 1.0),
        frame_times_s=frame_times,
        sources=[f"{path.name}#{i}" for i in range(pixels.shape[0])] if pixels.shape[0] > 1 else [path.name],
        name=path.stem,
        window=_window_from([ds]) or Window.from_percentiles(frames),
        header=header,
        raw=pixels if np.issubdtype(pixels.dtype, np.integer) else None,
        rescale=(float(slopes[0]), float(intercepts[0])),
        geometry=geometry if all(g is not None for g in geometry) else None,
        path=path,
    )


# ---------------------------------------------------------------------------------------------
# PNG folders


def natural_key(name: str) -> list:
    """Sort key that orders ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


def _read_png_folder(folder: Path, files: list[Path]) -> Scan:
    import cv2

    files = sorted(files, key=lambda f: natural_key(f.name))
    images = []
    for f in files:
        image = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise ScanError(f"{f}: cannot be read as a PNG image")
        if image.ndim == 3:
            channels = image.shape[2]
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if channels == 4 else cv2.COLOR_BGR2GRAY)
        if images and image.shape != images[0].shape:
            raise ScanError(
                f"{f}: frame is {image.shape[1]} x {image.shape[0]} but {files[0].name} is "
                f"{images[0].shape[1]} x {images[0].shape[0]}; frames of one scan must have one size"
            )
        images.append(image)
    raw = np.stack(images)
    manifest = _png_manifest(folder)
    spacing = tuple(manifest.get("pixel_spacing_mm", (1.0, 1.0)))
    slope, intercept = manifest.get("rescale", (1.0, 0.0)) if raw.dtype == np.uint16 else (1.0, 0.0)
    frames = raw.astype(np.float32) * np.float32(slope) + np.float32(intercept)
    times = manifest.get("frame_times_s")
    window = manifest.get("window")
    if raw.dtype == np.uint8:
        window = {"center": 127.5, "width": 255.0}
    scan = Scan.from_arrays(
        frames,
        pixel_spacing_mm=spacing,
        name=folder.name,
        header={"bits_stored": int(raw.dtype.itemsize * 8)},
        sources=[f.name for f in files],
        raw=raw,
        rescale=(float(slope), float(intercept)),
        window=Window(float(window["center"]), float(window["width"])) if window else None,
        frame_times_s=np.asarray(times, dtype=float) if times and len(times) == len(files) else None,
    )
    scan.path = folder
    if not manifest:
        scan.header["warnings"] = ["PNG folder without manifest.json: 1 mm x 1 mm pixels assumed"]
    return scan


def _png_manifest(folder: Path) -> dict:
    """Spacing, rescale, window and times from a ``manifest.json`` written by ``utmr convert``."""
    path = folder / MANIFEST_NAME
    if not path.is_file():
        return {}
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ScanError(f"{path}: not valid JSON ({error})") from error
    if not isinstance(manifest, dict):
        raise ScanError(f"{path}: expected a JSON object")
    return manifest
