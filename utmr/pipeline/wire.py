"""Stage 9: order the markers along the wire, pick the tip end, fit and sample a spline.

Points are ``[x, y]`` in px (x = column, y = row, centre of the top-left pixel at (0, 0)).

Ordering: the markers are joined by their minimum spanning tree (Euclidean) and the wire is
the tree's longest path (its diameter), walked from one end to the other. This follows a
curved wire in any direction (S-curves, U-turns) as long as neighbouring markers along the
wire are closer to each other than to markers on other parts of the wire. Markers off that
path (side branches of the tree, usually false detections) are left out of the wire;
``Wire.order`` says which input markers were used. With ``straightest_ends``, where several
leaves of the tree hang from the path's next-to-last marker, the one turning least from the
path's direction ends it instead of the farthest. A wire that loops back onto itself is not
supported.

Tip choice (first rule that decides; ``Wire.tip_rule`` names it):

1. "largest": ``marker_size`` given and the largest marker on the path is at least
   :data:`SIZE_RATIO` times as large as every other one (the tip marker is the big one). It is
   the tip. If it is not an end of the path but at most :data:`MAX_AHEAD_OF_TIP` markers from
   one, the markers beyond it are taken for false detections ahead of the tip and left out;
   farther inside the path this rule does not decide.
2. "end_size": ``marker_size`` given and the two end markers differ in size by at least
   :data:`SIZE_RATIO`: the larger end is the tip.
3. "score": ``marker_score`` given and the end scores differ by at least
   :data:`SCORE_MARGIN`: the higher-scoring end is the tip.
4. "border": ``mask`` given and the ends' distances to the image border differ by at least
   :data:`BORDER_MARGIN_PX`: the end farther from the border is the tip (the wire enters the
   field of view across the border, so its trailing end is the one near it).
5. "upper": otherwise the upper end (smaller y; then smaller x) is the tip.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, splprep
from scipy.spatial.distance import cdist

SIZE_RATIO = 1.2
MAX_AHEAD_OF_TIP = 2
SCORE_MARGIN = 0.1
BORDER_MARGIN_PX = 1.0
DUPLICATE_PX = 1e-6  # markers closer than this along both axes are one


@dataclass(frozen=True)
class Wire:
    """A wire fitted through ordered markers, everything from the tip backwards.

    ``markers_xy`` (m, 2) the markers used, in order along the wire from the tip;
    ``order`` (m,) int their indices into the ``markers_xy`` given to :func:`fit_wire`;
    ``tip_xy`` (2,) the tip marker; ``tip_rule`` which rule chose the tip ("largest",
    "end_size", "score", "border" or "upper", see the module docstring); ``spline_xy`` (k, 2) spline samples from the tip,
    ``k = samples_per_gap * (m - 1) + 1``, sample ``i * samples_per_gap`` lying exactly on
    marker ``i``; ``arc_length_px`` (k,) length along the sampled spline from the tip in px.
    """

    markers_xy: np.ndarray
    order: np.ndarray
    tip_xy: np.ndarray
    tip_rule: str
    spline_xy: np.ndarray
    arc_length_px: np.ndarray


@functools.lru_cache(maxsize=16)
def _fractions(samples_per_gap: int) -> np.ndarray:
    """``i / samples_per_gap`` for i = 0 .. samples_per_gap - 1 (cached, read-only)."""
    fractions = np.arange(samples_per_gap) / samples_per_gap
    fractions.setflags(write=False)
    return fractions


def _minimum_spanning_tree(dist: list[list[float]]) -> list[list[int]]:
    """Neighbour lists of the minimum spanning tree of a dense distance matrix (Prim, O(m^2)
    plain Python: markers are few). Nodes outside the tree are kept in index order with their
    distance to it, so ties go to the lowest index."""
    m = len(dist)
    neighbours: list[list[int]] = [[] for _ in range(m)]
    rest = list(range(1, m))
    best = dist[0][1:]
    parent = [0] * (m - 1)
    while rest:
        k = best.index(min(best))
        j, pj = rest.pop(k), parent.pop(k)
        del best[k]
        neighbours[j].append(pj)
        neighbours[pj].append(j)
        row = dist[j]
        for k, i in enumerate(rest):
            if row[i] < best[k]:
                best[k] = row[i]
                parent[k] = j
    return neighbours


def _tree_distances(neighbours: list[list[int]], dist: list[list[float]], start: int):
    """Path lengths from ``start`` to every node of the tree, and each node's predecessor."""
    length = [-1.0] * len(neighbours)
    pred = [-1] * len(neighbours)
    length[start] = 0.0
    stack = [start]
    while stack:
        i = stack.pop()
        for j in neighbours[i]:
            if length[j] < 0:
                length[j] = length[i] + dist[i][j]
                pred[j] = i
                stack.append(j)
    return length, pred


def _longest_tree_path(points: np.ndarray, *, straightest_ends: bool = False) -> list[int]:
    """Indices of the points along the diameter of their Euclidean minimum spanning tree; with
    ``straightest_ends``, each end of it then replaced by the leaf of the same next-to-last
    point that turns least from the path's last step (see :func:`_straighten_end`)."""
    dist = cdist(points, points).tolist()
    neighbours = _minimum_spanning_tree(dist)
    from_first, _ = _tree_distances(neighbours, dist, 0)
    a = max(range(len(from_first)), key=from_first.__getitem__)
    from_a, pred = _tree_distances(neighbours, dist, a)
    path = [max(range(len(from_a)), key=from_a.__getitem__)]
    while path[-1] != a:
        path.append(pred[path[-1]])
    path = path[::-1]
    if straightest_ends and len(path) >= 3:
        xy = points.tolist()
        path = _straighten_end(_straighten_end(path, neighbours, xy)[::-1], neighbours, xy)[::-1]
    return path


def _straighten_end(path: list[int], neighbours: list[list[int]], xy: list[list[float]]) -> list[int]:
    """``path`` (at least 3 points) with its last point replaced by the tree leaf hanging from
    the next-to-last point whose step turns least from the step before it: a wire runs on
    smoothly, so of two leaves at the end the farther one off to the side is the false one.
    Leaves on the next-to-last point itself (repeats, within :data:`DUPLICATE_PX`) do not
    count, and a path whose last step is such a repeat is left as it is."""
    before, last = path[-3], path[-2]
    ax, ay = xy[last][0] - xy[before][0], xy[last][1] - xy[before][1]
    leaves = [j for j in neighbours[last] if len(neighbours[j]) == 1 and j != before
              and max(abs(xy[j][0] - xy[last][0]), abs(xy[j][1] - xy[last][1])) > DUPLICATE_PX]
    if len(leaves) < 2 or max(abs(ax), abs(ay)) <= DUPLICATE_PX:
        return path

    def turn(j: int) -> float:
        bx, by = xy[j][0] - xy[last][0], xy[j][1] - xy[last][1]
        return float(np.arctan2(abs(ax * by - ay * bx), ax * bx + ay * by))

    return path[:-1] + [min(leaves, key=lambda j: (turn(j), j))]


def _largest_is_tip(path: list[int], size: list[float]) -> list[int] | None:
    """``path`` cut at and starting from its dominant largest marker (rule 1), or None (also
    when a size on the path is NaN)."""
    sizes = [size[i] for i in path]
    if any(v != v for v in sizes):
        return None
    big = sizes.index(max(sizes))
    if not sizes[big] >= SIZE_RATIO * max(sizes[:big] + sizes[big + 1 :]):
        return None
    before, after = big, len(path) - 1 - big
    if min(before, after) > MAX_AHEAD_OF_TIP:
        return None
    return path[big:] if before <= after else path[: big + 1][::-1]


def _tip_is_last(ends_xy, ends_size, ends_score, shape) -> tuple[bool, str]:
    """Whether the tip is the second of the two end markers (``ends_xy`` two [x, y] px, sizes
    and scores two floats or None), and the rule (2-5) that decided."""
    if ends_size is not None:
        small, large = sorted(ends_size)
        if (small > 0 and large / small >= SIZE_RATIO) or (small <= 0 < large):
            return ends_size[1] > ends_size[0], "end_size"
    if ends_score is not None and abs(ends_score[1] - ends_score[0]) >= SCORE_MARGIN:
        return ends_score[1] > ends_score[0], "score"
    (x0, y0), (x1, y1) = ends_xy
    if shape is not None:
        h, w = shape
        b0 = min(min(x0, w - 1 - x0), min(y0, h - 1 - y0))
        b1 = min(min(x1, w - 1 - x1), min(y1, h - 1 - y1))
        if abs(b1 - b0) >= BORDER_MARGIN_PX:
            return b1 > b0, "border"
    return (y1, x1) < (y0, x0), "upper"


def fit_wire(
    markers_xy,
    *,
    mask=None,
    marker_score=None,
    marker_size=None,
    samples_per_gap: int = 10,
    degree: int = 2,
    straightest_ends: bool = False,
) -> Wire:
    """Order ``markers_xy`` (m, 2) px along the wire, choose the tip and fit a spline.

    ``mask`` (rows, cols) bool vessel mask, used only for its shape (tip rule 4);
    ``marker_score`` / ``marker_size`` (m,) per-marker score and diameter in px (tip rules
    1-3, see the module docstring). The spline is ``scipy.interpolate.splprep`` of degree
    ``min(degree, m - 1)`` through the ordered markers (interpolating, ``s=0``) with
    chord-length parameters; each gap between markers is sampled ``samples_per_gap`` times at
    equal parameter steps. Repeated markers (within 1e-6 px) count once. ``straightest_ends``:
    at each end of the ordering path, of the leaves hanging from the next-to-last marker the one
    turning least from the path's direction ends it (not the farthest).

    Raises ValueError("fewer than 2 markers") when fewer than two distinct markers remain,
    and ValueError for a bad ``samples_per_gap`` or ``degree``.
    """
    pts = np.asarray(markers_xy, np.float64).reshape(-1, 2)
    if samples_per_gap < 1 or int(samples_per_gap) != samples_per_gap:
        raise ValueError(f"samples_per_gap must be a whole number >= 1, got {samples_per_gap}")
    if not 1 <= degree <= 5 or int(degree) != degree:
        raise ValueError(f"spline degree must be 1..5, got {degree}")
    if not np.isfinite(pts).all():
        raise ValueError("marker positions must be finite")
    if len(pts) < 2:
        raise ValueError("fewer than 2 markers")
    xy = pts.tolist()
    path = _longest_tree_path(pts, straightest_ends=straightest_ends) if len(pts) > 2 else [0, 1]
    path = path[:1] + [j for i, j in zip(path, path[1:])
                       if max(abs(xy[j][0] - xy[i][0]), abs(xy[j][1] - xy[i][1])) > DUPLICATE_PX]
    if len(path) < 2:
        raise ValueError("fewer than 2 markers")
    size = None if marker_size is None else np.asarray(marker_size, np.float64).reshape(-1).tolist()
    cut = None if size is None else _largest_is_tip(path, size)
    if cut is not None:
        path, rule = cut, "largest"
    else:
        ends = (path[0], path[-1])
        score = None if marker_score is None else np.asarray(marker_score, np.float64).reshape(-1).tolist()
        last, rule = _tip_is_last([xy[e] for e in ends], None if size is None else [size[e] for e in ends],
                                  None if score is None else [score[e] for e in ends],
                                  None if mask is None else np.shape(mask))
        if last:
            path = path[::-1]
    order = np.array(path, int)
    ordered = pts.take(order, 0)
    m = len(ordered)
    gaps = ordered[1:] - ordered[:-1]
    u = np.empty(m)
    u[0] = 0.0
    np.cumsum(np.hypot(gaps[:, 0], gaps[:, 1]), out=u[1:])
    u /= u[-1]
    k = min(int(degree), m - 1)
    (knots, coefficients, k), _ = splprep(ordered.T, u=u, k=k, s=0)
    # parameters of the samples: samples_per_gap equal steps across each gap, then the end
    us = np.empty(samples_per_gap * (m - 1) + 1)
    np.add(u[:-1, None], (u[1:] - u[:-1])[:, None] * _fractions(int(samples_per_gap)),
           out=us[:-1].reshape(m - 1, samples_per_gap))
    us[-1] = 1.0
    # BSpline evaluates both coordinates in one call, with the same de Boor recurrence as splev
    spline = BSpline.construct_fast(knots, np.array(coefficients).T, k)(us)
    steps = spline[1:] - spline[:-1]
    arc = np.empty(len(us))
    arc[0] = 0.0
    np.cumsum(np.hypot(steps[:, 0], steps[:, 1]), out=arc[1:])
    return Wire(
        markers_xy=ordered,
        order=order,
        tip_xy=ordered[0].copy(),
        tip_rule=rule,
        spline_xy=spline,
        arc_length_px=arc,
    )
