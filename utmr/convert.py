"""Converting a scan to PNG frames, an MP4 and a manifest (``utmr convert`` and the converter page).

PNGs are written at the native matrix, lossless: 16-bit PNGs hold the stored integer values
exactly (``Scan.raw``); 8-bit PNGs hold the frames through the one series window, so frames do
not flicker. The whole output folder is built under a temporary name and renamed into place
(:func:`utmr.atomic.atomic_directory`): an interrupted or failed run leaves nothing half-written.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from utmr.atomic import atomic_directory, check_not_holding
from utmr.errors import UtmrError
from utmr.scan import MANIFEST_NAME, Scan, Window

MANIFEST_FORMAT = "utmr.convert-manifest"
MANIFEST_VERSION = 1
VIDEO_NAME = "scan.mp4"


class ConversionCancelled(UtmrError):
    """The user cancelled a conversion; nothing was written."""


@dataclass
class ConvertReport:
    """What a conversion wrote and what it could not use."""

    out_dir: Path
    n_frames: int
    pngs: list[str]
    video: str | None
    skipped: list[tuple[str, str]] = field(default_factory=list)
    lost: list[tuple[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no frame was lost (skipped non-image files do not count)."""
        return not self.lost


def frame_png_name(index: int, source: str) -> str:
    """``0000_IM_0011.png``: frame index first (sorts in frame order), then the source file name."""
    stem = Path(source.replace("#", "_")).stem or "frame"
    return f"{index:04d}_{stem}.png"


def encode_png(image: np.ndarray) -> bytes:
    """Lossless PNG bytes of a uint8 or uint16 single-channel (or RGB) image."""
    if image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"PNG frames must be uint8 or uint16, got {image.dtype}")
    ok, buffer = cv2.imencode(".png", image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise UtmrError("OpenCV could not encode a PNG frame")
    return buffer.tobytes()


def frame_pixels_16(scan: Scan, index: int) -> np.ndarray:
    """Stored values of frame ``index`` as uint16, exactly; refuses values that do not fit."""
    if scan.raw is None:
        raise UtmrError(f"{scan.name}: has no stored integer values; use 8-bit output")
    raw = scan.raw[index]
    if raw.min() < 0 or raw.max() > 65535:
        raise UtmrError(f"{scan.name}: stored values {raw.min()}..{raw.max()} do not fit a 16-bit PNG")
    return raw.astype(np.uint16)


def write_video(path: Path, frames_u8: list[np.ndarray] | np.ndarray, fps: float) -> None:
    """An MP4 (MPEG-4 part 2, ``mp4v``) of uint8 gray or RGB frames at ``fps`` frames per second.

    Odd sizes are padded by one black pixel, as the codec needs even dimensions.
    """
    first = np.asarray(frames_u8[0])
    height, width = first.shape[:2]
    size = (width + width % 2, height + height % 2)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
    if not writer.isOpened():
        raise UtmrError(f"{path}: OpenCV cannot open an MP4 writer here")
    try:
        for frame in frames_u8:
            frame = np.asarray(frame)
            bgr = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR) if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
            writer.write(cv2.copyMakeBorder(bgr, 0, size[1] - height, 0, size[0] - width, cv2.BORDER_CONSTANT))
    finally:
        writer.release()


def convert_scan(
    scan: Scan,
    out_dir: str | Path,
    *,
    bits: int = 8,
    fps: float | None = None,
    video: bool = True,
    window: Window | None = None,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> ConvertReport:
    """Write ``scan`` to ``out_dir``: one PNG per frame, ``scan.mp4`` and ``manifest.json``.

    ``bits`` is 8 (series window, or ``window``) or 16 (stored values, exact). ``fps`` defaults
    to the scan's own frame rate (2 fps when the scan has no times). ``progress(done, total)``
    is called per frame; ``cancelled()`` returning True stops the run and leaves nothing.
    """
    if bits not in (8, 16):
        raise UtmrError(f"--bits must be 8 or 16, not {bits}")
    window = window or scan.window
    fps = float(fps or scan.frame_rate_hz or 2.0)
    if fps <= 0:
        raise UtmrError(f"--fps must be positive, not {fps}")
    out_dir = Path(out_dir)
    check_not_holding(out_dir, [scan.path])
    total = scan.n_frames + (1 if video else 0)
    names: list[str] = []
    with atomic_directory(out_dir, force=force) as tmp:
        for index in range(scan.n_frames):
            if cancelled and cancelled():
                raise ConversionCancelled(f"{out_dir}: conversion cancelled; nothing was written")
            pixels = frame_pixels_16(scan, index) if bits == 16 else scan.display(index, window)
            name = frame_png_name(index, scan.sources[index])
            (tmp / name).write_bytes(encode_png(pixels))
            names.append(name)
            if progress:
                progress(index + 1, total)
        if video:
            write_video(tmp / VIDEO_NAME, [scan.display(i, window) for i in range(scan.n_frames)], fps)
            if progress:
                progress(total, total)
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "scan": scan.name,
            "source": str(scan.path) if scan.path else None,
            "bits": bits,
            "rescale": list(scan.rescale) if bits == 16 else [1.0, 0.0],
            "window": {"center": window.center, "width": window.width},
            "pixel_spacing_mm": list(scan.pixel_spacing_mm),
            "image_size": list(scan.image_size),
            "frame_times_s": [None if not np.isfinite(t) else float(t) for t in scan.frame_times_s],
            "fps": fps,
            "video": VIDEO_NAME if video else None,
            "frames": [
                {"index": i, "png": name, "source": source}
                for i, (name, source) in enumerate(zip(names, scan.sources))
            ],
            "skipped": [{"file": f, "reason": why} for f, why in scan.skipped],
            "lost": [{"file": f, "reason": why} for f, why in scan.lost],
        }
        (tmp / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return ConvertReport(
        out_dir=out_dir,
        n_frames=scan.n_frames,
        pngs=names,
        video=VIDEO_NAME if video else None,
        skipped=list(scan.skipped),
        lost=list(scan.lost),
    )
