"""What one run of the chain on one frame gives: :class:`FrameResult`.

It holds every intermediate image (for the workbench's stage viewer), the marker candidates,
the markers, the wire (tip and spline), the wall distances, the tip angle, the risk colours, the
time each stage took and, for each stage that did not run, why. Display images that are only
drawn for people (the spectrum, the RGB pictures) are made on first access, so a run whose
images nobody looks at (``utmr detect``) does not pay for them.

Coordinates are ``[x, y]`` px of the native matrix (x = column, y = row, centre of the top-left
pixel at (0, 0)); distances in mm use the frame's pixel spacing ``(row, col)``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from utmr.pipeline.dog import DOG_SOURCE
from utmr.pipeline.fft_filter import log_magnitude_spectrum
from utmr.pipeline.grouping import Markers
from utmr.pipeline.markers import BLOB_SOURCE, Candidates
from utmr.pipeline.motion import MOTION_SOURCE
from utmr.pipeline.params import Params
from utmr.pipeline.slicing import log_histogram
from utmr.pipeline.tip_angle import TipAngle
from utmr.pipeline.tracking import Track
from utmr.pipeline.walls import WallDistance
from utmr.pipeline.wire import Wire

IMAGE_NAMES = (
    "input", "sliced", "spectrum", "filtered", "edges", "morphology", "mask", "masked",
    "second_pass", "candidates", "markers", "overlay",
)
"""Names of :attr:`FrameResult.images`, in chain order."""

TEMPLATE_COLORS = ((0, 200, 255), (255, 170, 0), (220, 80, 255), (60, 255, 140))
BLOB_COLOR = (255, 70, 70)
DOG_COLOR = (255, 255, 60)
MOTION_COLOR = (255, 255, 255)
MARKER_COLOR = (255, 230, 0)
RECOVERED_COLOR = (0, 255, 160)  # markers the tracking stage recovered from the previous frame
TIP_COLOR = (255, 40, 40)
_SHIFT = 4
_ONE = 1 << _SHIFT


class LazyImages(Mapping):
    """An ordered, read-only mapping ``name -> image`` whose entries are made on first access.

    A value is a 2-D uint8 array (gray), a 3-D uint8 RGB array, or ``None`` when the stage gave
    no image (see :attr:`FrameResult.reasons`).
    """

    def __init__(self, makers: Mapping[str, Callable[[], np.ndarray | None]]):
        self._makers = dict(makers)
        self._made: dict[str, np.ndarray | None] = {}

    def __getitem__(self, name: str) -> np.ndarray | None:
        if name not in self._made:
            self._made[name] = self._makers[name]()
        return self._made[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._makers)

    def __len__(self) -> int:
        return len(self._makers)

    def is_made(self, name: str) -> bool:
        """Whether ``name`` has been made already (for tests and profiling)."""
        return name in self._made


def _pt(xy) -> tuple[int, int]:
    return int(round(float(xy[0]) * _ONE)), int(round(float(xy[1]) * _ONE))


def draw_candidates(image_u8: np.ndarray, candidates: Candidates) -> np.ndarray:
    """RGB picture of ``image_u8`` with one circle per candidate, coloured by its source
    (template 0..3: :data:`TEMPLATE_COLORS`; blob: :data:`BLOB_COLOR`; DoG: :data:`DOG_COLOR`;
    motion: :data:`MOTION_COLOR`), radius half its size."""
    rgb = cv2.cvtColor(image_u8, cv2.COLOR_GRAY2RGB)
    for xy, source, size in zip(candidates.xy, candidates.source, candidates.size_px):
        color = {BLOB_SOURCE: BLOB_COLOR, DOG_SOURCE: DOG_COLOR, MOTION_SOURCE: MOTION_COLOR}.get(
            int(source), TEMPLATE_COLORS[int(source) % len(TEMPLATE_COLORS)])
        radius = int(round(max(0.5 * float(size), 1.5) * _ONE))
        cv2.circle(rgb, _pt(xy), radius, color, 1, cv2.LINE_AA, _SHIFT)
    return rgb


def draw_markers(image_u8: np.ndarray, markers_xy: np.ndarray, tip_xy=None, recovered=None) -> np.ndarray:
    """RGB picture of ``image_u8`` with a cross on each marker (a diagonal one in
    :data:`RECOVERED_COLOR` where ``recovered`` ((m,) bool) says the tracking stage recovered it
    from the previous frame) and a circle on the tip."""
    rgb = cv2.cvtColor(image_u8, cv2.COLOR_GRAY2RGB)
    arm = 3 * _ONE
    flags = np.zeros(len(markers_xy), bool) if recovered is None else np.asarray(recovered, bool)
    for xy, flag in zip(markers_xy, flags):
        x, y = _pt(xy)
        if flag:
            cv2.line(rgb, (x - arm, y - arm), (x + arm, y + arm), RECOVERED_COLOR, 1, cv2.LINE_AA, _SHIFT)
            cv2.line(rgb, (x - arm, y + arm), (x + arm, y - arm), RECOVERED_COLOR, 1, cv2.LINE_AA, _SHIFT)
            continue
        cv2.line(rgb, (x - arm, y), (x + arm, y), MARKER_COLOR, 1, cv2.LINE_AA, _SHIFT)
        cv2.line(rgb, (x, y - arm), (x, y + arm), MARKER_COLOR, 1, cv2.LINE_AA, _SHIFT)
    if tip_xy is not None:
        cv2.circle(rgb, _pt(tip_xy), 4 * _ONE, TIP_COLOR, 1, cv2.LINE_AA, _SHIFT)
    return rgb


def spectrum_image(image: np.ndarray) -> np.ndarray:
    """uint8 picture of ``log(1 + |FFT(image)|)``, zero frequency at the centre, scaled so the
    largest value is 255."""
    spectrum = log_magnitude_spectrum(image)
    peak = float(spectrum.max())
    if peak <= 0:
        return np.zeros(spectrum.shape, np.uint8)
    return np.clip(np.rint(spectrum * (255.0 / peak)), 0, 255).astype(np.uint8)


def _finite_list(values) -> list:
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(values, np.float64).ravel()]


def _xy_list(xy) -> list:
    return [[float(x), float(y)] for x, y in np.asarray(xy, np.float64).reshape(-1, 2)]


@dataclass(frozen=True, eq=False)
class FrameResult:
    """Everything one run of the chain gave for one frame.

    Images (:attr:`images`, names :data:`IMAGE_NAMES`): ``input`` .. ``second_pass`` are the
    stages' uint8 outputs (a switched-off stage shows its input; ``mask`` is 0/255 and ``None``
    with no mask; ``spectrum`` is the log magnitude of the filtered image's spectrum);
    ``candidates``, ``markers`` and ``overlay`` are RGB pictures.

    ``seed_xy`` is the flood-fill seed used and ``seed_source`` where it came from
    (``"argument"``, ``"preset"`` or ``"auto"``); ``mask`` the vessel mask (bool; the fill grown
    into the bright rim along the wall when ``mask.bright_grow_px`` says so) or ``None``;
    ``bbox`` the fill's bounding box ``(x0, y0, x1, y1)`` (end excluded), inside which
    candidates are searched (templates: grown by ``templates.roi_margin_px``), or ``None``;
    ``window`` the search window ``(x0, y0, x1, y1)`` the filter, edges, morphology and fill ran
    in (``mask.window_px``; their images are 0 outside it), ``None`` for the whole frame.
    ``template_candidates`` and ``blob_candidates`` (with the DoG and motion stages' candidates;
    their ``source`` tells them apart) are both kept; ``candidates`` is the two together. ``markers`` are all grouped markers (after the tracking stage: with those recovered
    from the previous frame, flagged in ``recovered``, and without those on static voids);
    ``wire_markers`` the indices of those the
    wire stage kept (the main chain, see ``wire.max_gap_mm``): those on the fitted wire first,
    from the tip, then the rest. They are the detections (:meth:`to_frame_entry`). ``walls`` holds the wall distance of each spline sample (px and mm) and
    the wall point hit; ``min_index`` is the spline sample nearest the wall. ``risk_rgb`` is one
    RGB colour per spline segment (between consecutive samples). ``timings_ms`` gives each stage's time in this run (0 for a
    stage reused from the cache, listed in ``cached``), ``reasons`` why a stage did not run.
    ``track`` is what the next frame's run takes as ``previous`` (its tracking prior).
    """

    frame_index: int | None
    params: Params
    spacing_mm: tuple[float, float]
    images: LazyImages
    seed_xy: tuple[float, float] | None
    seed_source: str | None
    mask: np.ndarray | None
    bbox: tuple[int, int, int, int] | None
    template_candidates: Candidates
    blob_candidates: Candidates
    markers: Markers
    wire_markers: np.ndarray
    wire: Wire | None
    walls: WallDistance | None
    min_index: int | None
    tip_angle: TipAngle | None
    risk_rgb: np.ndarray | None
    filter_response: np.ndarray | None
    timings_ms: dict[str, float]
    reasons: dict[str, str]
    cached: frozenset[str] = field(default_factory=frozenset)
    total_ms: float = 0.0
    recovered: np.ndarray | None = None
    track: Track | None = None
    window: tuple[int, int, int, int] | None = None

    @functools.cached_property
    def candidates(self) -> Candidates:
        """Template and blob candidates together (templates first)."""
        return Candidates.concat(self.template_candidates, self.blob_candidates)

    @functools.cached_property
    def histogram(self) -> np.ndarray:
        """``log(1 + count)`` of the input's 256 gray levels, for display."""
        return log_histogram(self.images["input"])

    @property
    def tip_xy(self) -> np.ndarray | None:
        return None if self.wire is None else self.wire.tip_xy

    @property
    def spline_xy(self) -> np.ndarray | None:
        return None if self.wire is None else self.wire.spline_xy

    @property
    def wall_distance_mm(self) -> np.ndarray | None:
        return None if self.walls is None else self.walls.distance_mm

    @property
    def min_distance_mm(self) -> float | None:
        """Smallest wall distance along the wire in mm, or ``None``."""
        if self.walls is None or self.min_index is None:
            return None
        return float(self.walls.distance_mm[self.min_index])

    @property
    def min_point_xy(self) -> np.ndarray | None:
        """The spline sample nearest the wall, or ``None``."""
        if self.wire is None or self.min_index is None:
            return None
        return self.wire.spline_xy[self.min_index]

    @property
    def min_wall_xy(self) -> np.ndarray | None:
        """The wall point nearest the wire, or ``None``."""
        if self.walls is None or self.min_index is None:
            return None
        return self.walls.wall_xy[self.min_index]

    @property
    def detected_xy(self) -> np.ndarray:
        """The detections: the markers the wire stage kept (``(k, 2)`` [x, y] px)."""
        return self.markers.xy[self.wire_markers]

    def to_frame_entry(self) -> dict[str, Any]:
        """The per-frame keys of a detections file: ``points`` (:attr:`detected_xy`, those on
        the wire first, from the tip), ``confidence`` (their scores), ``recovered`` (per point:
        recovered by the tracking stage from the previous frame rather than detected), ``tip``, ``spline``,
        ``wall_distance_mm`` (per spline sample; ``None`` where no wall was hit),
        ``tip_angle_deg`` and ``seconds`` (the chain's time). Missing results are ``None``
        (lists: empty)."""
        points = self.detected_xy
        confidence = self.markers.score[self.wire_markers]
        angle = None if self.tip_angle is None else float(self.tip_angle.angle_deg)
        return {
            "points": _xy_list(points),
            "confidence": _finite_list(confidence),
            "recovered": [] if self.recovered is None else [bool(v) for v in self.recovered[self.wire_markers]],
            "tip": None if self.wire is None else [float(v) for v in self.wire.tip_xy],
            "spline": [] if self.wire is None else _xy_list(self.wire.spline_xy),
            "wall_distance_mm": [] if self.walls is None else _finite_list(self.walls.distance_mm),
            "tip_angle_deg": angle if angle is None or math.isfinite(angle) else None,
            "seconds": self.total_ms / 1000.0,
        }
