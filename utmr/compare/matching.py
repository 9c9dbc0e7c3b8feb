"""One-to-one matching of truth points and detections in one frame.

Points are ``(k, 2)`` arrays of ``[x, y]`` pixels (x = column, y = row). Distances are in mm,
``hypot(dx * col_spacing, dy * row_spacing)`` with ``spacing_mm = (row_spacing, col_spacing)``.
A pair is allowed when its distance is at most ``cutoff_mm``. Every truth point ends up
matched (correct) or missed; every detection matched (correct) or incorrect.

Two methods:

- ``"optimal"``: the largest possible number of allowed pairs and, among those, the smallest
  total distance (``scipy.optimize.linear_sum_assignment`` on distances, with a prohibitive cost
  for pairs beyond the cutoff). Assigning on raw distances and dropping long pairs afterwards
  can lose matches — a far-away stray point can pull a truth point off its close detection —
  so the cutoff is applied inside the assignment.
- ``"greedy"`` (the thesis's method): repeatedly take the nearest remaining allowed pair and
  remove both points. Ties are broken by the points' coordinates, so the result does not depend
  on the order the points are listed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

METHODS = ("optimal", "greedy")


@dataclass(frozen=True)
class FrameMatch:
    """The matching of one frame.

    ``truth_index[i]`` and ``detection_index[i]`` form pair ``i`` (indices into the inputs),
    pairs sorted by truth index. ``dx_mm``/``dy_mm`` are detection minus truth along x (columns)
    and y (rows) in mm, ``error_mm`` their hypotenuse. ``missed`` lists truth indices without a
    detection, ``incorrect`` detection indices without a truth point.
    """

    truth_index: np.ndarray
    detection_index: np.ndarray
    missed: np.ndarray
    incorrect: np.ndarray
    dx_mm: np.ndarray
    dy_mm: np.ndarray
    error_mm: np.ndarray

    @property
    def n_correct(self) -> int:
        return int(self.truth_index.size)

    @property
    def n_missed(self) -> int:
        return int(self.missed.size)

    @property
    def n_incorrect(self) -> int:
        return int(self.incorrect.size)

    @property
    def n_truth(self) -> int:
        return self.n_correct + self.n_missed

    @property
    def n_detections(self) -> int:
        return self.n_correct + self.n_incorrect


def as_points(xy, name: str = "points") -> np.ndarray:
    """``xy`` as a ``(k, 2)`` float64 array; raises ``ValueError`` for another shape or NaN."""
    array = np.asarray(xy, dtype=np.float64)
    if array.size == 0:
        return np.zeros((0, 2), dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name}: expected a (k, 2) array of [x, y], got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name}: contains NaN or infinity")
    return array


def _offsets(truth: np.ndarray, detections: np.ndarray, spacing_mm) -> tuple[np.ndarray, np.ndarray]:
    row_mm, col_mm = spacing_mm
    dx = (detections[:, 0][None, :] - truth[:, 0][:, None]) * float(col_mm)
    dy = (detections[:, 1][None, :] - truth[:, 1][:, None]) * float(row_mm)
    return dx, dy


def offsets_mm(truth_xy, detections_xy, *, spacing_mm) -> tuple[np.ndarray, np.ndarray]:
    """All pairwise offsets detection minus truth in mm: ``(dx, dy)``, each ``(t, d)``."""
    return _offsets(as_points(truth_xy, "truth"), as_points(detections_xy, "detections"), spacing_mm)


def _optimal(dist: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Only points with at least one allowed partner take part, so points out of everyone's
    # reach cannot change the result. A prohibitive cost larger than any total of allowed
    # distances makes the assignment first maximise the number of allowed pairs, then
    # minimise their total distance.
    rows_in = np.flatnonzero(allowed.any(axis=1))
    cols_in = np.flatnonzero(allowed.any(axis=0))
    sub_allowed = allowed[rows_in][:, cols_in]
    sub_dist = dist[rows_in][:, cols_in]
    penalty = 1.0 + 2.0 * float(sub_dist[sub_allowed].sum())
    rows, cols = linear_sum_assignment(np.where(sub_allowed, sub_dist, penalty))
    keep = sub_allowed[rows, cols]
    return rows_in[rows[keep]], cols_in[cols[keep]]


def _greedy(
    dist: np.ndarray, allowed: np.ndarray, truth: np.ndarray, detections: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    ti, di = np.nonzero(allowed)
    order = np.lexsort(
        (detections[di, 1], detections[di, 0], truth[ti, 1], truth[ti, 0], dist[ti, di])
    )
    used_t = np.zeros(dist.shape[0], dtype=bool)
    used_d = np.zeros(dist.shape[1], dtype=bool)
    rows, cols = [], []
    for k in order:
        a, b = ti[k], di[k]
        if not used_t[a] and not used_d[b]:
            used_t[a] = used_d[b] = True
            rows.append(a)
            cols.append(b)
    return np.asarray(rows, dtype=np.intp), np.asarray(cols, dtype=np.intp)


def match_frame(
    truth_xy, detections_xy, *, spacing_mm, cutoff_mm: float = 5.0, method: str = "optimal"
) -> FrameMatch:
    """Pair truth points and detections of one frame one-to-one.

    ``truth_xy``, ``detections_xy``: ``(t, 2)`` and ``(d, 2)`` ``[x, y]`` pixels.
    ``spacing_mm``: ``(row, col)`` pixel spacing in mm. ``cutoff_mm``: longest allowed pair
    (inclusive) in mm. ``method``: ``"optimal"`` or ``"greedy"`` (see the module docstring).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not (np.isfinite(cutoff_mm) and cutoff_mm > 0):
        raise ValueError(f"cutoff_mm: expected a positive number of mm, got {cutoff_mm!r}")
    truth = as_points(truth_xy, "truth")
    detections = as_points(detections_xy, "detections")
    dx, dy = _offsets(truth, detections, spacing_mm)
    dist = np.hypot(dx, dy)
    allowed = dist <= cutoff_mm
    if not allowed.any():
        rows = cols = np.zeros(0, dtype=np.intp)
    elif method == "optimal":
        rows, cols = _optimal(dist, allowed)
    else:
        rows, cols = _greedy(dist, allowed, truth, detections)
    order = np.argsort(rows, kind="stable")
    rows, cols = rows[order], cols[order]
    unmatched_truth = np.ones(truth.shape[0], dtype=bool)
    unmatched_truth[rows] = False
    unmatched_detections = np.ones(detections.shape[0], dtype=bool)
    unmatched_detections[cols] = False
    return FrameMatch(
        truth_index=rows,
        detection_index=cols,
        missed=np.flatnonzero(unmatched_truth),
        incorrect=np.flatnonzero(unmatched_detections),
        dx_mm=dx[rows, cols],
        dy_mm=dy[rows, cols],
        error_mm=dist[rows, cols],
    )
