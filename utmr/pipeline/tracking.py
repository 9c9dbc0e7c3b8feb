"""Stage 8b: the previous frame's detections as a prior for this one.

Frames arrive a few per second and the wire moves little between them: it slides along its
own path when pushed or pulled, and holds still in between. Two things follow, both used here
(causally: only frames before this one count).

* **Recovery.** A marker found in the previous frame and not in this one is looked for where
  the wire's shift (the median displacement of the markers found in both) has taken it. It is
  placed at its void's detrended dark centroid (:func:`utmr.pipeline.subpixel.detrended_centroid`)
  and kept when the void is deep enough in units of the local noise: a weaker test than the
  detectors' own, since the position is known in advance.
* **Static voids.** A dark spot that stays put while most of the wire's markers move is not on
  the wire (an air bubble, a clip). Each such sighting is remembered for the rest of the scan;
  detections where a spot was sighted ``confirm`` times or more are dropped (the newest
  :data:`MAX_SIGHTINGS` sightings count).

What one frame hands the next is a :class:`Track`. Points are ``[x, y]`` in px (x = column,
y = row, centre of the top-left pixel at (0, 0)).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from utmr.pipeline import subpixel
from utmr.pipeline.grouping import Markers

MIN_MOVING_PAIRS = 2  # markers that must be seen moving (and at least half of those paired) before
# a mark staying put counts as static: a tip flexing while the shaft holds still is not the wire moving
MAX_SIGHTINGS = 200  # the newest sightings of spots staying put that a track keeps
VESSEL_BOXES = 8  # the latest vessel fills a track keeps the boxes of (their union is the search window's core)
_FRAME_NUMBERS = itertools.count()  # a number of its own for each frame a track keeps


@dataclass(frozen=True, eq=False)
class Track:
    """What a frame hands to the next: its ``frame_index``, its detections (``markers``, with
    their scores and sizes), for each in how many frames it has been detected (``age`` (m,)
    int, counting the frames it was followed through) and for how many in a row it has been
    recovered rather than detected (``coast`` (m,) int, 0 for a detection), the sightings
    so far of spots that stayed put while the wire moved (``still_xy`` (s, 2) [x, y] px), and
    the latest input frames up to this one, oldest first, for the motion stage (``recent``,
    read-only uint8 arrays, each with an identity in ``recent_ids``: equal identities, equal
    frames), and the bounding boxes ``(x0, y0, x1, y1)`` (px, ends excluded) of the vessel
    fills of the latest frames up to this one with a fill (``vessel_boxes``, oldest first, at
    most :data:`VESSEL_BOXES`) for the next frame's search window."""

    frame_index: int | None
    markers: Markers
    age: np.ndarray
    coast: np.ndarray
    still_xy: np.ndarray
    recent: tuple[np.ndarray, ...] = field(default=(), repr=False)
    recent_ids: tuple = ()
    vessel_boxes: tuple[tuple[int, int, int, int], ...] = ()

    @property
    def key(self) -> tuple:
        """A value that changes whenever what the next frame's tracking stage reads from this
        track changes."""
        size = b"" if self.markers.size_px is None else self.markers.size_px.tobytes()
        return (self.frame_index, self.markers.xy.tobytes(), self.markers.score.tobytes(), size,
                self.age.tobytes(), self.coast.tobytes(), self.still_xy.tobytes())

    def with_frame(self, image: np.ndarray, keep: int, frame_id=None) -> "Track":
        """This track with ``image`` appended to its recent frames (a read-only copy), of which
        the last ``keep`` (>= 0) stay. ``frame_id`` is a hashable value equal only for equal
        frames (for instance a checksum); by default a number of its own."""
        frame = np.array(image, np.uint8, copy=True)
        frame.flags.writeable = False
        start = max(len(self.recent) + 1 - keep, 0)
        frame_id = ("frame", next(_FRAME_NUMBERS)) if frame_id is None else frame_id
        return replace(self, recent=(self.recent + (frame,))[start:],
                       recent_ids=(self.recent_ids + (frame_id,))[start:])


def latest_boxes(boxes: tuple, box: tuple[int, int, int, int] | None) -> tuple:
    """``boxes`` (a track's ``vessel_boxes``) with ``box`` (a fill's bounding box; None: no
    fill) appended, of which the latest :data:`VESSEL_BOXES` stay."""
    return boxes if box is None else (boxes + (tuple(box),))[-VESSEL_BOXES:]


@dataclass(frozen=True)
class Tracked:
    """The tracking stage's result: the ``markers`` to fit the wire to, for each its ``age``
    and ``coast`` (as in :class:`Track`; a coast of 0: detected in this frame), how many
    detections were ``dropped`` on static voids, the ``still_xy`` sightings so far (for the
    next frame's :class:`Track`) and the ``static_xy`` (n, 2) voids confirmed so far."""

    markers: Markers
    age: np.ndarray
    coast: np.ndarray
    dropped: int
    still_xy: np.ndarray
    static_xy: np.ndarray


def _pairs(a: np.ndarray, b: np.ndarray, within_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Mutual nearest neighbours between the points ``a`` (n, 2) and ``b`` (m, 2) at most
    ``within_px`` apart: index arrays into ``a`` and into ``b``."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    to_b, to_a = d.argmin(axis=1), d.argmin(axis=0)
    rows = np.arange(len(a))
    ia = ((to_a[to_b] == rows) & (d[rows, to_b] <= within_px)).nonzero()[0]
    return ia, to_b[ia]


def _nearest_px(points: np.ndarray, others: np.ndarray) -> np.ndarray:
    """For each of ``points`` (n, 2) the distance (px) to the nearest of ``others`` (inf if none)."""
    if len(others) == 0:
        return np.full(len(points), np.inf)
    return np.hypot(points[:, None, 0] - others[None, :, 0], points[:, None, 1] - others[None, :, 1]).min(axis=1)


def _median_shift(moves: np.ndarray) -> np.ndarray:
    """The per-axis median of the displacements ``moves`` (k, 2); zero for fewer than two."""
    if len(moves) < 2:
        return np.zeros(2)
    ordered = np.sort(moves, axis=0)
    half = len(ordered) // 2
    return ordered[half] if len(ordered) % 2 else 0.5 * (ordered[half - 1] + ordered[half])


def _still_of(current_xy: np.ndarray, ib: np.ndarray, moves: np.ndarray, *, still_px: float,
              moved_px: float) -> np.ndarray:
    """The paired detections ``current_xy[ib]`` whose displacement ``moves`` is at most
    ``still_px`` while :data:`MIN_MOVING_PAIRS` or more, and at least half of the pairs, moved
    ``moved_px`` or more."""
    moved = np.hypot(moves[:, 0], moves[:, 1])
    moving = np.count_nonzero(moved >= moved_px)
    if moving < MIN_MOVING_PAIRS or 2 * moving < len(moved):
        return np.zeros((0, 2))
    return current_xy[ib[moved <= still_px]]


def wire_shift(previous_xy: np.ndarray, current_xy: np.ndarray, *, match_px: float) -> np.ndarray:
    """The wire's shift (px, [dx, dy]) from the previous frame to this one: the median
    displacement of the markers paired (mutual nearest, at most ``match_px`` apart) between
    ``previous_xy`` and ``current_xy``; zero with fewer than two pairs."""
    ia, ib = _pairs(previous_xy, current_xy, match_px)
    return _median_shift(current_xy[ib] - previous_xy[ia])


def still_sightings(previous_xy: np.ndarray, current_xy: np.ndarray, *, match_px: float, still_px: float,
                    moved_px: float) -> np.ndarray:
    """The detections of ``current_xy`` that stayed within ``still_px`` of where they were in
    ``previous_xy`` while at least :data:`MIN_MOVING_PAIRS` others, and at least half of the
    pairs, moved ``moved_px`` or more (pairs: mutual nearest, at most ``match_px`` apart) —
    (k, 2) [x, y] px."""
    ia, ib = _pairs(previous_xy, current_xy, match_px)
    return _still_of(current_xy, ib, current_xy[ib] - previous_xy[ia], still_px=still_px, moved_px=moved_px)


def static_voids(still_xy: np.ndarray, *, reach_px: float, confirm: int) -> np.ndarray:
    """The sightings of ``still_xy`` (s, 2) with at least ``confirm`` sightings (itself
    included) within ``reach_px`` of them; none when ``confirm`` is 0."""
    still_xy = np.asarray(still_xy, np.float64).reshape(-1, 2)
    if confirm <= 0 or len(still_xy) == 0:
        return np.zeros((0, 2))
    d = np.hypot(still_xy[:, None, 0] - still_xy[None, :, 0], still_xy[:, None, 1] - still_xy[None, :, 1])
    return still_xy[(d <= reach_px).sum(axis=1) >= confirm]


def track_markers(image: np.ndarray, markers: Markers, previous: Track | None, *, lumen: np.ndarray | None,
                  match_px: float = 4.0, gate_px: float = 3.0, min_peak: float = 1.0, min_mean: float = 0.5,
                  min_depth: float = 0.0, min_age: int = 2, max_coast: int = 20, min_roundness: float = 0.0, radius_px: float = 1.5,
                  ring_width_px: float = 2.2, still_px: float = 0.7, moved_px: float = 1.5,
                  static_reach_px: float = 1.5, static_confirm: int = 2) -> Tracked:
    """This frame's ``markers`` with the ``previous`` frame's :class:`Track` as a prior.

    ``image`` is the input frame and ``lumen`` the vessel mask (2-D bool) the voids are
    measured in; with no previous track (the first frame, or frames not in order) or no lumen
    the markers pass through. Static voids: a detection staying within ``still_px`` while the
    wire moved (:func:`still_sightings`) is a sighting; detections within ``static_reach_px``
    of a spot sighted ``static_confirm`` times (0: never) are dropped. Recovery: each previous
    detection of at least ``min_age`` frames recovered fewer than ``max_coast`` frames in a row
    (0: none is recovered), moved by :func:`wire_shift`, with no marker within ``gate_px`` of
    it is placed
    by :func:`~utmr.pipeline.subpixel.detrended_centroid` (``radius_px``, ``ring_width_px``)
    and kept when it lies in the lumen, not on a static void, at least ``gate_px`` from every
    other marker, with a peak contrast of ``min_peak`` and a mean contrast of ``min_mean``
    noise standard deviations, a peak depth of at least ``min_depth`` of the lumen's level
    there (0: no test) and a roundness of at least ``min_roundness``. A recovered
    marker keeps the previous detection's score, size and age and has a ``count`` of 0. A
    detection within ``gate_px`` of a previous one's shifted position is that marker one frame
    older. Distances are px.
    """
    still = np.zeros((0, 2)) if previous is None else previous.still_xy
    if previous is None or lumen is None:
        nothing = np.zeros(len(markers), int)
        return Tracked(markers, nothing + 1, nothing, 0, still, static_voids(still, reach_px=static_reach_px,
                                                                 confirm=static_confirm))
    before = previous.markers
    if len(before) == 0:  # nothing to pair, follow or recover: only the static voids apply
        static = static_voids(still, reach_px=static_reach_px, confirm=static_confirm)
        on_static = _nearest_px(markers.xy, static) <= static_reach_px
        kept = markers.subset(~on_static)
        none = np.zeros(len(kept), int)
        return Tracked(kept, none + 1, none, int(np.count_nonzero(on_static)), still, static)
    ia, ib = _pairs(before.xy, markers.xy, match_px)
    moves = markers.xy[ib] - before.xy[ia]
    still = np.concatenate([still, _still_of(markers.xy, ib, moves, still_px=still_px, moved_px=moved_px)])
    still = still[-MAX_SIGHTINGS:]
    static = static_voids(still, reach_px=static_reach_px, confirm=static_confirm)
    on_static = _nearest_px(markers.xy, static) <= static_reach_px
    kept = markers.subset(~on_static)
    predicted = before.xy + _median_shift(moves)
    age = np.ones(len(kept), int)
    followed, now = _pairs(predicted, kept.xy, gate_px)
    age[now] += previous.age[followed]
    missing = ((_nearest_px(predicted, kept.xy) > gate_px) & (previous.coast < max_coast)
               & (previous.age >= min_age)).nonzero()[0]
    h, w = lumen.shape
    inside = np.array([i for i, (x, y) in zip(missing.tolist(), predicted[missing].tolist())
                       if -0.5 < x < w - 0.5 and -0.5 < y < h - 0.5], int)
    found = np.zeros(0, int)
    xy = np.zeros((0, 2))
    if len(inside):
        placed = subpixel.detrended_centroid(image, predicted[inside], lumen=lumen, radius_px=radius_px,
                                             ring_width_px=ring_width_px, contrast=True)
        col, row = np.minimum(np.maximum(np.rint(placed.xy).astype(int), 0), (w - 1, h - 1)).T
        good = (lumen[row, col] & (placed.peak_contrast >= min_peak) & (placed.mean_contrast >= min_mean)
                & ((min_depth <= 0.0) | (placed.peak_depth >= min_depth))
                & ~(placed.roundness < min_roundness) & np.isfinite(placed.roundness)
                & (_nearest_px(placed.xy, static) > static_reach_px) & (_nearest_px(placed.xy, kept.xy) > gate_px))
        chosen: list[int] = []
        for i in good.nonzero()[0]:  # in the previous frame's order: the first of two close ones wins
            if not chosen or _nearest_px(placed.xy[i:i + 1], placed.xy[chosen])[0] > gate_px:
                chosen.append(i)
        found, xy = inside[chosen], placed.xy[chosen]
    if len(found) == 0:
        return Tracked(kept, age, np.zeros(len(kept), int), int(np.count_nonzero(on_static)), still, static)
    size = None if kept.size_px is None or before.size_px is None else np.concatenate(
        [kept.size_px, before.size_px[found]])
    joined = Markers(xy=np.vstack([kept.xy, xy]), score=np.concatenate([kept.score, before.score[found]]),
                     count=np.concatenate([kept.count, np.zeros(len(found), kept.count.dtype)]), size_px=size)
    order = np.lexsort((joined.xy[:, 0], joined.xy[:, 1]))  # as Markers.moved_to sorts
    coast = np.concatenate([np.zeros(len(kept), int), previous.coast[found] + 1])[order]
    age = np.concatenate([age, previous.age[found]])[order]
    return Tracked(joined.moved_to(joined.xy), age, coast, int(np.count_nonzero(on_static)), still, static)
