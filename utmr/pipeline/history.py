"""Running frames of one scan in any order, each with its prior.

The tracking and motion stages take the previous frame's :class:`~utmr.pipeline.tracking.Track`
(``Chain.run(..., previous=)``). ``utmr detect`` runs the frames in order, so every frame has
it. A viewer or a labeller jumps about: :class:`TrackHistory` keeps the tracks of the frames it
ran, and before a frame whose predecessor it has no track of, it runs the frames before it
first (:func:`prior_frames` of them), so the frame comes out as in order, or nearly so.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from utmr.pipeline.chain import Chain
from utmr.pipeline.params import Params
from utmr.pipeline.result import FrameResult
from utmr.pipeline.tracking import VESSEL_BOXES, Track

TRACKING_PRIOR_FRAMES = 2
"""Frames run before a frame without a prior when only the tracking stage needs one."""


def prior_frames(params: Params) -> int:
    """How many frames before a frame to run to build its prior: the largest of what the stages
    that read it need, 0 if none does. The tracking stage needs :data:`TRACKING_PRIOR_FRAMES`,
    the mask stage's search window (``mask.window_px``)
    :data:`~utmr.pipeline.tracking.VESSEL_BOXES` (the union of that many fills is its core),
    the motion stage its ``frames``."""
    frames = TRACKING_PRIOR_FRAMES if params.enabled("tracking") else 0
    if params.enabled("mask") and params["mask"]["window_px"] > 0:
        frames = max(frames, VESSEL_BOXES)
    if params.enabled("motion"):
        frames = max(frames, int(params["motion"]["frames"]))
    return frames


class TrackHistory:
    """Runs frames on one :class:`Chain` and keeps the latest ``max_tracks`` tracks by frame
    index. Not thread-safe; :meth:`clear` when the scan or the detection parameters change."""

    def __init__(self, chain: Chain | None = None, *, max_tracks: int = 64) -> None:
        if int(max_tracks) < 1:
            raise ValueError(f"max_tracks must be at least 1, got {max_tracks}")
        self.chain = chain if chain is not None else Chain()
        self.max_tracks = int(max_tracks)
        self.tracks: dict[int, Track] = {}

    def clear(self) -> None:
        self.tracks.clear()

    def run(self, frame_of: Callable[[int], np.ndarray], index: int, *, spacing_mm=(1.0, 1.0),
            params: Params | None = None, seed_xy=None, reach: int | None = None) -> FrameResult:
        """Frame ``index`` (its image ``frame_of(index)``, uint8) through the chain with the
        previous frame's track as its prior; without one, up to ``reach`` frames before it
        (default :func:`prior_frames`) are run first, starting after the newest frame before it
        that has a track."""
        params = params if params is not None else self.chain.params
        start = index
        reach = prior_frames(params) if reach is None else int(reach)
        while start > 0 and index - start < reach and start - 1 not in self.tracks:
            start -= 1
        result = None
        for i in range(start, index + 1):
            result = self.chain.run(frame_of(i), spacing_mm=spacing_mm, seed_xy=seed_xy, frame_index=i,
                                    params=params, previous=self.tracks.get(i - 1))
            self._keep(i, result.track)
        return result

    def _keep(self, index: int, track: Track) -> None:
        self.tracks.pop(index, None)
        self.tracks[index] = track  # the latest last
        while len(self.tracks) > self.max_tracks:
            del self.tracks[next(iter(self.tracks))]
