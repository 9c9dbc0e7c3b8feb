"""Scoring detections against truth: per frame (the live score) and over a whole run.

This is the one scoring module: ``utmr compare``, the comparison page, the player's live
score and any parameter search call it. Points are ``[x, y]`` pixels, distances and offsets in
mm (detection minus truth), the cutoff in mm (default 5 mm). Truth frames marked
``"unlabelled"`` are skipped and listed in :attr:`RunScore.skipped_frames`.

Definitions: recall (detection rate) = correct / truth, precision = correct / detections,
F1 = 2 correct / (truth + detections); each is NaN when its denominator is 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from utmr.compare.matching import METHODS, FrameMatch, as_points, match_frame
from utmr.compare.statistics import ErrorStats, TestResult, error_stats, shapiro_wilk
from utmr.points import PointsFile, PointsFileError, spacing_equal

DEFAULT_CUTOFF_MM = 5.0


def _ratio(numerator: float, denominator: float) -> float:
    return float(numerator) / float(denominator) if denominator else math.nan


@dataclass(frozen=True)
class FrameScore:
    """The score of one frame: its :class:`FrameMatch` and the counts and rates from it.
    ``frame`` is the frame index, or ``None`` when scored on its own."""

    frame: int | None
    match: FrameMatch

    @property
    def n_truth(self) -> int:
        return self.match.n_truth

    @property
    def n_detections(self) -> int:
        return self.match.n_detections

    @property
    def n_correct(self) -> int:
        return self.match.n_correct

    @property
    def n_missed(self) -> int:
        return self.match.n_missed

    @property
    def n_incorrect(self) -> int:
        return self.match.n_incorrect

    @property
    def recall(self) -> float:
        return _ratio(self.n_correct, self.n_truth)

    @property
    def precision(self) -> float:
        return _ratio(self.n_correct, self.n_detections)

    @property
    def f1(self) -> float:
        return _ratio(2 * self.n_correct, self.n_truth + self.n_detections)

    @property
    def mean_error_mm(self) -> float:
        """Mean distance of the matched pairs in mm; NaN without pairs."""
        return float(self.match.error_mm.mean()) if self.n_correct else math.nan


def score_frame(
    truth_xy,
    detections_xy,
    *,
    spacing_mm,
    cutoff_mm: float = DEFAULT_CUTOFF_MM,
    method: str = "optimal",
    frame: int | None = None,
) -> FrameScore:
    """Score one frame's detections (``(d, 2)`` ``[x, y]`` px) against its truth (``(t, 2)``).

    ``spacing_mm``: ``(row, col)`` mm per pixel; ``cutoff_mm``: longest allowed pair in mm;
    ``method``: ``"optimal"`` or ``"greedy"``; ``frame``: index recorded in the result.
    """
    match = match_frame(
        truth_xy, detections_xy, spacing_mm=spacing_mm, cutoff_mm=cutoff_mm, method=method
    )
    return FrameScore(frame=frame, match=match)


@dataclass(frozen=True)
class PerFrame:
    """One entry per scored frame, as columns. ``mean_error_mm``, ``recall`` and ``precision``
    are NaN where undefined."""

    frame: np.ndarray
    source: tuple[str, ...]
    n_truth: np.ndarray
    n_detections: np.ndarray
    n_correct: np.ndarray
    n_missed: np.ndarray
    n_incorrect: np.ndarray
    mean_error_mm: np.ndarray
    recall: np.ndarray
    precision: np.ndarray


@dataclass(frozen=True)
class Pairs:
    """Every matched pair of a run: its frame, offsets detection minus truth (mm) and distance."""

    frame: np.ndarray
    dx_mm: np.ndarray
    dy_mm: np.ndarray
    error_mm: np.ndarray


@dataclass(frozen=True)
class Totals:
    """Counts and rates over all scored frames. ``frames_without_detection`` lists the scored
    frames in which nothing at all was detected."""

    n_frames: int
    n_skipped: int
    n_truth: int
    n_detections: int
    n_correct: int
    n_missed: int
    n_incorrect: int
    recall: float
    precision: float
    f1: float
    incorrect_per_frame: float
    frames_without_detection: tuple[int, ...]


@dataclass(frozen=True)
class RunScore:
    """The score of one run (one detections file) against the truth."""

    label: str
    truth_name: str
    detections_name: str
    method: str
    cutoff_mm: float
    pixel_spacing_mm: tuple[float, float]
    frames: tuple[FrameScore, ...]
    skipped_frames: tuple[int, ...]
    per_frame: PerFrame
    pairs: Pairs
    totals: Totals
    error: ErrorStats
    normality: TestResult


def check_comparable(
    truth: PointsFile,
    detections: PointsFile,
    *,
    truth_name: str = "truth",
    detections_name: str = "detections",
) -> None:
    """Raise :class:`PointsFileError` naming both files if image size, pixel spacing or frame
    count disagree, or if the truth is not a file of kind ``"truth"``."""
    if truth.kind != "truth":
        raise PointsFileError(
            f"{truth_name}: kind is {truth.kind!r}; the first file must be the truth (kind 'truth')"
        )
    problems = []
    if tuple(truth.image_size) != tuple(detections.image_size):
        problems.append(
            f"image_size {list(detections.image_size)} vs {list(truth.image_size)} in {truth_name}"
        )
    if not spacing_equal(truth.pixel_spacing_mm, detections.pixel_spacing_mm):
        problems.append(
            f"pixel_spacing_mm {list(detections.pixel_spacing_mm)} vs "
            f"{list(truth.pixel_spacing_mm)} in {truth_name}"
        )
    if truth.n_frames != detections.n_frames:
        problems.append(f"{detections.n_frames} frames vs {truth.n_frames} in {truth_name}")
    if problems:
        raise PointsFileError(
            f"{detections_name}: does not match the truth: " + "; ".join(problems)
        )


def score_run(
    truth: PointsFile,
    detections: PointsFile | Sequence,
    *,
    cutoff_mm: float = DEFAULT_CUTOFF_MM,
    method: str = "optimal",
    label: str | None = None,
    truth_name: str = "truth",
    detections_name: str = "detections",
) -> RunScore:
    """Score a run frame by frame against ``truth`` (a points file of kind truth).

    ``detections`` is a points file, or one ``(k, 2)`` ``[x, y]`` array per frame (for a
    parameter search that has not written a file). Frames ``"unlabelled"`` in the truth (or in
    a second truth file given as detections) are skipped. Distances use the truth's pixel
    spacing; files whose size, spacing or frame count disagree are refused
    (:class:`PointsFileError`). ``label`` names the run in tables (default ``detections_name``).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(detections, PointsFile):
        check_comparable(truth, detections, truth_name=truth_name, detections_name=detections_name)
        det_xy = [f.points for f in detections.frames]
        det_unlabelled = [not f.labelled for f in detections.frames]
    else:
        if truth.kind != "truth":
            raise PointsFileError(f"{truth_name}: kind is {truth.kind!r}; expected a truth file")
        det_xy = list(detections)
        if len(det_xy) != truth.n_frames:
            raise PointsFileError(
                f"{detections_name}: {len(det_xy)} frames vs {truth.n_frames} in {truth_name}"
            )
        det_unlabelled = [False] * len(det_xy)

    spacing = truth.pixel_spacing_mm
    frames: list[FrameScore] = []
    skipped: list[int] = []
    sources: list[str] = []
    for truth_frame, xy, unlabelled in zip(truth.frames, det_xy, det_unlabelled):
        if not truth_frame.labelled or unlabelled:
            skipped.append(truth_frame.frame)
            continue
        try:
            points = as_points(xy, f"frame {truth_frame.frame}")
        except ValueError as error:
            raise PointsFileError(f"{detections_name}: {error}") from None
        frames.append(
            score_frame(
                truth_frame.points,
                points,
                spacing_mm=spacing,
                cutoff_mm=cutoff_mm,
                method=method,
                frame=truth_frame.frame,
            )
        )
        sources.append(truth_frame.source)

    per_frame = _per_frame(frames, sources)
    pairs = _pairs(frames)
    totals = _totals(per_frame, len(skipped))
    return RunScore(
        label=label if label is not None else detections_name,
        truth_name=truth_name,
        detections_name=detections_name,
        method=method,
        cutoff_mm=float(cutoff_mm),
        pixel_spacing_mm=(float(spacing[0]), float(spacing[1])),
        frames=tuple(frames),
        skipped_frames=tuple(skipped),
        per_frame=per_frame,
        pairs=pairs,
        totals=totals,
        error=error_stats(pairs.error_mm, pairs.dx_mm, pairs.dy_mm),
        normality=shapiro_wilk(pairs.error_mm),
    )


def _rates(numerator: np.ndarray, denominator: np.ndarray) -> np.ndarray:
    out = np.full(numerator.shape, np.nan)
    np.divide(numerator, denominator, out=out, where=denominator > 0)
    return out


def _per_frame(frames: list[FrameScore], sources: list[str]) -> PerFrame:
    counts = np.array(
        [(f.n_truth, f.n_detections, f.n_correct, f.n_missed, f.n_incorrect) for f in frames],
        dtype=np.int64,
    ).reshape(-1, 5)
    n_truth, n_det, n_correct, n_missed, n_incorrect = counts.T
    return PerFrame(
        frame=np.array([f.frame for f in frames], dtype=np.int64),
        source=tuple(sources),
        n_truth=n_truth,
        n_detections=n_det,
        n_correct=n_correct,
        n_missed=n_missed,
        n_incorrect=n_incorrect,
        mean_error_mm=np.array([f.mean_error_mm for f in frames], dtype=np.float64),
        recall=_rates(n_correct, n_truth),
        precision=_rates(n_correct, n_det),
    )


def _pairs(frames: list[FrameScore]) -> Pairs:
    if not frames:
        empty = np.zeros(0)
        return Pairs(np.zeros(0, dtype=np.int64), empty, empty.copy(), empty.copy())
    return Pairs(
        frame=np.concatenate(
            [np.full(f.n_correct, f.frame, dtype=np.int64) for f in frames]
        ),
        dx_mm=np.concatenate([f.match.dx_mm for f in frames]),
        dy_mm=np.concatenate([f.match.dy_mm for f in frames]),
        error_mm=np.concatenate([f.match.error_mm for f in frames]),
    )


def _totals(per_frame: PerFrame, n_skipped: int) -> Totals:
    n_truth = int(per_frame.n_truth.sum())
    n_det = int(per_frame.n_detections.sum())
    n_correct = int(per_frame.n_correct.sum())
    n_frames = int(per_frame.frame.size)
    return Totals(
        n_frames=n_frames,
        n_skipped=n_skipped,
        n_truth=n_truth,
        n_detections=n_det,
        n_correct=n_correct,
        n_missed=int(per_frame.n_missed.sum()),
        n_incorrect=int(per_frame.n_incorrect.sum()),
        recall=_ratio(n_correct, n_truth),
        precision=_ratio(n_correct, n_det),
        f1=_ratio(2 * n_correct, n_truth + n_det),
        incorrect_per_frame=_ratio(int(per_frame.n_incorrect.sum()), n_frames),
        frames_without_detection=tuple(int(i) for i in per_frame.frame[per_frame.n_detections == 0]),
    )
