"""Stage 8: candidates closer than a distance are one marker, placed at their weighted centroid.

:func:`merge_close` merges markers again once they have been moved (the chain's final sub-pixel
placement, :mod:`utmr.pipeline.subpixel`, can bring two onto one void).

Points are ``[x, y]`` in px (x = column, y = row, centre of the top-left pixel at (0, 0)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from utmr.pipeline.markers import Candidates


@dataclass(frozen=True)
class Markers:
    """The markers of one frame, sorted by y then x.

    ``xy`` (m, 2) float64 sub-pixel ``[x, y]`` in px, the score-weighted centroid of the
    marker's candidates; ``score`` (m,) the highest score among them; ``count`` (m,) int how
    many candidates were merged; ``size_px`` (m,) their score-weighted mean diameter in px
    (None when unknown).
    """

    xy: np.ndarray
    score: np.ndarray
    count: np.ndarray
    size_px: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.score)

    def moved_to(self, xy: np.ndarray) -> Markers:
        """These markers at the new positions ``xy`` ((m, 2) [x, y] px), sorted again by y then x."""
        xy = np.asarray(xy, dtype=np.float64).reshape(len(self), 2)
        order = np.lexsort((xy[:, 0], xy[:, 1]))
        size = None if self.size_px is None else self.size_px[order]
        return Markers(xy=xy[order], score=self.score[order], count=self.count[order], size_px=size)

    def subset(self, keep: np.ndarray) -> Markers:
        """The markers where ``keep`` ((m,) bool) is true, in their order."""
        keep = np.asarray(keep, bool)
        size = None if self.size_px is None else self.size_px[keep]
        return Markers(xy=self.xy[keep], score=self.score[keep], count=self.count[keep], size_px=size)

    @staticmethod
    def empty() -> Markers:
        """No markers."""
        return Markers(xy=np.zeros((0, 2)), score=np.zeros(0), count=np.zeros(0, int), size_px=np.zeros(0))


def distance_mm_to_px(distance_mm: float, spacing_mm) -> float:
    """A distance in mm as px, using the mean of the (row, col) pixel spacing in mm."""
    row, col = (float(v) for v in spacing_mm)
    if not (row > 0 and col > 0):
        raise ValueError(f"pixel spacing must be positive, got {spacing_mm}")
    return float(distance_mm) / (0.5 * (row + col))


_DENSE_MAX = 128
"""Up to this many candidates the pairs come from the dense distance matrix (cheaper than a
k-d tree for few points) and are joined in plain Python (cheaper than numpy for few)."""


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected-component labels 0..k-1 of n nodes joined by the pairs ``(a[i], b[i])``,
    numbered in order of each component's lowest node."""
    root = np.arange(n)
    if len(a):
        while True:
            low = np.minimum(root[a], root[b])
            before = root.copy()
            np.minimum.at(root, a, low)
            np.minimum.at(root, b, low)
            root = root[root]
            if (root == before).all():
                break
    # root[i] is now the lowest node of i's component: number the roots in increasing order.
    rank = (root == np.arange(n)).cumsum() - 1
    return rank[root]


def linked_groups(n: int, a: list[int], b: list[int]) -> tuple[list[int], int]:
    """Connected-component labels 0..k-1 of n nodes joined by the pairs ``(a[i], b[i])``
    (numbered in order of each component's lowest node, as :func:`_components`), and k: a
    union-find in plain Python, for few nodes."""
    root = list(range(n))
    for i, j in zip(a, b):
        while root[i] != i:
            i = root[i]
        while root[j] != j:
            j = root[j]
        if i < j:
            root[j] = i
        elif j < i:
            root[i] = j
    labels = [0] * n
    k = 0
    for i in range(n):
        r = root[i]
        if r == i:
            labels[i] = k
            k += 1
        else:
            while root[r] != r:
                r = root[r]
            labels[i] = labels[r]
    return labels, k


def _labels(xy: np.ndarray, distance_px: float) -> tuple[np.ndarray, int]:
    """Single-linkage labels of the candidates at ``xy`` (see :func:`_components`) and their
    number: up to :data:`_DENSE_MAX` candidates the pairs come from the dense distance matrix
    and are joined in plain Python, beyond that from a k-d tree and joined in numpy."""
    n = len(xy)
    if n <= _DENSE_MAX:
        a, b = np.nonzero(cdist(xy, xy, "sqeuclidean") <= distance_px * distance_px)
        upper = a < b  # each pair once, no self-pairs
        labels, k = linked_groups(n, a[upper].tolist(), b[upper].tolist())
        return np.array(labels), k
    pairs = cKDTree(xy).query_pairs(distance_px, output_type="ndarray")
    labels = _components(n, pairs[:, 0], pairs[:, 1])
    return labels, int(labels.max()) + 1


def group_candidates(candidates: Candidates, *, distance_px: float) -> Markers:
    """Merge candidates into markers by single linkage within ``distance_px`` (px).

    Two candidates whose positions are at most ``distance_px`` apart belong to the same marker,
    and so does every chain of such neighbours. A marker's position is the centroid of its
    candidates weighted by score (scores below 1e-6 count as 1e-6, so a marker always has a
    position); its score the highest candidate score; its size the score-weighted mean size.

    Deterministic: the candidates are first put in a canonical order (by x, y, score, source,
    size), so any permutation of the same candidates gives bit-identical markers. Output is
    sorted by y, then x.
    """
    if distance_px < 0:
        raise ValueError(f"grouping distance must be >= 0 px, got {distance_px}")
    n = len(candidates)
    if n == 0:
        return Markers.empty()
    order = np.lexsort(
        (candidates.size_px, candidates.source, candidates.score, candidates.xy[:, 1], candidates.xy[:, 0])
    )
    xy = candidates.xy.take(order, 0)
    score = candidates.score[order]
    size = candidates.size_px[order]
    labels, m = _labels(xy, float(distance_px))
    return _merged(xy, score, None, size, labels, m)


def merge_close(markers: Markers, *, distance_px: float) -> Markers:
    """``markers`` with those that came within ``distance_px`` (px) of each other (single
    linkage, as :func:`group_candidates`) merged: score-weighted centroid, highest score,
    summed counts, score-weighted size. Markers that stay apart are returned as they are."""
    if len(markers) < 2:
        return markers
    labels, m = _labels(markers.xy, float(distance_px))
    if m == len(markers):
        return markers
    size = markers.size_px if markers.size_px is not None else np.full(len(markers), np.nan)
    return _merged(markers.xy, markers.score, markers.count, size, labels, m)


def _merged(xy: np.ndarray, score: np.ndarray, count: np.ndarray | None, size: np.ndarray, labels: np.ndarray,
            m: int) -> Markers:
    """The ``m`` markers of the groups ``labels`` of points ``xy`` with ``score``, ``count``
    (None: one each) and ``size``, sorted by y then x."""
    weight = np.maximum(score, 1e-6)
    wsum = np.bincount(labels, weight, m)
    cx = np.bincount(labels, weight * xy[:, 0], m) / wsum
    cy = np.bincount(labels, weight * xy[:, 1], m) / wsum
    best = np.full(m, -np.inf)
    np.maximum.at(best, labels, score)
    total = np.bincount(labels, minlength=m) if count is None else np.bincount(labels, count, m).astype(int)
    msize = np.bincount(labels, weight * size, m) / wsum
    out = np.lexsort((cx, cy))
    return Markers(
        xy=np.column_stack([cx, cy]).take(out, 0), score=best[out], count=total[out], size_px=msize[out]
    )
