"""What the player draws and says about one :class:`~utmr.pipeline.result.FrameResult`, without Qt.

:func:`wire_segments` gives the wire as a polyline with one risk colour per segment;
:func:`measurements` the numbers the final view states (minimum wall distance in mm and where,
tip angle, markers); :func:`export_frame` the overlay picture written to an MP4;
:func:`timing_rows` the per-stage timing readout. Coordinates are ``[x, y]`` px of the native
matrix (x = column, y = row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from utmr.pipeline.chain import UNKNOWN_RGB
from utmr.pipeline.result import FrameResult
from utmr.pipeline.risk import draw_overlay
from utmr.pipeline.schema import SCHEMA

STAGE_LABELS = {
    "input": "Input (series window)",
    "sliced": "Sliced, with histogram",
    "spectrum": "Filter spectrum",
    "filtered": "Filtered",
    "edges": "Edges",
    "morphology": "Morphology",
    "mask": "Mask",
    "masked": "Masked",
    "second_pass": "Second pass",
    "candidates": "Candidates",
    "markers": "Markers",
    "overlay": "Final overlay",
}
"""Labels of the chain's display images (:data:`utmr.pipeline.result.IMAGE_NAMES`); an image
without a label here is shown under its own name."""

IMAGE_STAGES = {
    "sliced": ("slicing",),
    "spectrum": ("filter",),
    "filtered": ("filter",),
    "edges": ("edges",),
    "morphology": ("morphology",),
    "mask": ("mask",),
    "masked": ("mask",),
    "second_pass": ("second_pass",),
    "candidates": ("templates", "blobs", "dog", "motion"),
    "markers": ("grouping",),
    "overlay": ("wire", "walls", "tip", "risk"),
}
"""The stages whose reasons (why they did not run) explain each display image."""


def stage_label(name: str) -> str:
    return STAGE_LABELS.get(name, name.replace("_", " ").capitalize())


def reasons_for(result: FrameResult, image_name: str) -> list[str]:
    """``"stage: reason"`` for the stages behind ``image_name`` that did not run."""
    return [f"{stage}: {result.reasons[stage]}" for stage in IMAGE_STAGES.get(image_name, ())
            if stage in result.reasons]


def reason_summary(reasons: dict[str, str]) -> str:
    """Why stages did not run, root causes first: ``"wire: fewer than 2 markers; so no walls,
    tip, risk"``. Switched-off stages are left out; stages that only lacked an earlier stage's
    result (reasons starting with ``"needs "``) are named, not explained again."""
    roots = [f"{stage}: {text}" for stage, text in reasons.items()
             if text != "switched off" and not text.startswith("needs ")]
    followers = [stage for stage, text in reasons.items() if text.startswith("needs ")]
    return "; ".join(roots + ([f"so no {', '.join(followers)}"] if followers else []))


def wire_segments(result: FrameResult) -> tuple[np.ndarray, np.ndarray] | None:
    """``(spline_xy (k, 2), segment_rgb (k - 1, 3) uint8)`` of the fitted wire, grey
    (:data:`~utmr.pipeline.chain.UNKNOWN_RGB`) where the risk is unknown; None without a wire."""
    if result.wire is None or len(result.wire.spline_xy) < 2:
        return None
    spline = np.asarray(result.wire.spline_xy, dtype=np.float64)
    colors = result.risk_rgb
    if colors is None or len(colors) != len(spline) - 1:
        colors = np.tile(np.array(UNKNOWN_RGB, np.uint8), (len(spline) - 1, 1))
    return spline, np.asarray(colors, dtype=np.uint8)


def colour_runs(spline_xy: np.ndarray, segment_rgb: np.ndarray, *, tolerance: int = 8
                ) -> list[tuple[np.ndarray, tuple[int, int, int]]]:
    """The wire as few polylines: consecutive segments whose colours stay within ``tolerance``
    (per channel, 0..255) of the first segment of their run form one run ``(points (n, 2), rgb
    of that first segment)``; neighbouring runs share their end point. (A view draws a few runs
    much faster than one line per segment.)"""
    points = np.asarray(spline_xy, dtype=np.float64).reshape(-1, 2)
    colours = np.asarray(segment_rgb, dtype=np.int64).reshape(-1, 3)
    if len(points) < 2 or len(colours) == 0:
        return []
    runs, start = [], 0
    for j in range(1, len(colours) + 1):
        if j == len(colours) or np.abs(colours[j] - colours[start]).max() > tolerance:
            runs.append((points[start:j + 1], tuple(int(v) for v in colours[start])))
            start = j
    return runs


@dataclass(frozen=True)
class Measurements:
    """The final view's numbers: minimum wall distance (mm) and the spline point ``min_xy``
    and wall point ``wall_xy`` where it occurs, the tip angle (deg), the tip and the marker count."""

    min_distance_mm: float | None
    min_xy: tuple[float, float] | None
    wall_xy: tuple[float, float] | None
    tip_angle_deg: float | None
    tip_xy: tuple[float, float] | None
    n_markers: int

    def lines(self) -> list[str]:
        """The numbers as short lines of text for people."""
        out = [f"{self.n_markers} marker{'s' if self.n_markers != 1 else ''}"]
        if self.min_distance_mm is not None and self.min_xy is not None:
            out.append(f"min wall distance {self.min_distance_mm:.2f} mm at ({self.min_xy[0]:.1f}, "
                       f"{self.min_xy[1]:.1f})")
        else:
            out.append("min wall distance: -")
        out.append(f"tip angle {self.tip_angle_deg:.1f} deg" if self.tip_angle_deg is not None else "tip angle: -")
        return out


def _xy(value) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))


def measurements(result: FrameResult) -> Measurements:
    angle = None if result.tip_angle is None else float(result.tip_angle.angle_deg)
    distance = result.min_distance_mm
    return Measurements(
        min_distance_mm=None if distance is None or not np.isfinite(distance) else float(distance),
        min_xy=_xy(result.min_point_xy),
        wall_xy=_xy(result.min_wall_xy),
        tip_angle_deg=None if angle is None or not np.isfinite(angle) else angle,
        tip_xy=_xy(result.tip_xy),
        n_markers=int(len(result.markers.xy)),
    )


def export_frame(result: FrameResult, *, scale: int = 2) -> np.ndarray:
    """The final overlay of ``result`` as RGB uint8, ``scale`` times the native size (pixel
    replication) with the wire in risk colours, markers, tip box, minimum distance (line to
    the wall and its value in mm) and the tip angle written on it."""
    m = measurements(result)
    segments = wire_segments(result)
    spline, colors = segments if segments is not None else (np.zeros((0, 2)), np.zeros((0, 3), np.uint8))
    return draw_overlay(
        result.images["input"],
        spline_xy=spline,
        segment_rgb=colors,
        markers_xy=result.markers.xy if result.wire is None else result.wire.markers_xy,
        tip_xy=m.tip_xy,
        tip_box=None if result.tip_angle is None else result.tip_angle.box,
        min_point=m.min_xy,
        min_wall_xy=m.wall_xy,
        min_label=None if m.min_distance_mm is None else f"{m.min_distance_mm:.1f} mm",
        angle_label=None if m.tip_angle_deg is None else f"{m.tip_angle_deg:.0f} deg",
        scale=scale,
    )


def timing_rows(result: FrameResult) -> list[tuple[str, str]]:
    """``(stage, "1.23 ms" | "cached" | "off")`` for every stage in chain order, then the total."""
    rows = []
    for stage in SCHEMA:
        if stage.name in result.cached:
            text = "cached"
        elif not result.params.enabled(stage.name):
            text = "off"
        else:
            text = f"{result.timings_ms.get(stage.name, 0.0):.2f} ms"
        rows.append((stage.name, text))
    rows.append(("total", f"{result.total_ms:.1f} ms"))
    return rows
