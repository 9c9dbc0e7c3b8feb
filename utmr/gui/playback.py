"""The player's clock, without Qt: which frame to show when, and how fast frames really appear.

A :class:`Playback` is told the wall-clock time (seconds, any monotonic origin, e.g.
``time.monotonic()``) by its caller; it never reads a clock itself, so it is tested with made-up
times. The caller polls :meth:`Playback.tick` from a timer and shows the frame it returns, then
calls :meth:`Playback.presented` when that frame is on screen (for the achieved rate and for
"show every frame").

Media time is where a frame sits in the recording, in seconds:

- ``mode="fixed"``: frame ``i`` is at ``i / base_fps``;
- ``mode="scanner"``: frame ``i`` is at the scan's own acquisition time ``frame_times_s[i]``
  (emulating the live stream); scans without usable times fall back to ``base_fps``.

Playback advances media time at ``speed`` (0.25x to 8x) media seconds per wall second.

- ``every_frame=False`` (skip frames to hold the rate): the frame shown is the last one whose
  media time has been reached; frames that were due while the caller was busy are skipped.
- ``every_frame=True`` (show every frame): the next frame is due one media interval (divided by
  ``speed``) after the previous one was presented, and not before it was presented; playback
  slows down rather than skip.
"""

from __future__ import annotations

import math
from collections import deque
import numpy as np

SPEEDS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
MIN_SPEED, MAX_SPEED = SPEEDS[0], SPEEDS[-1]
MODES = ("fixed", "scanner")
FPS_WINDOW_S = 2.0
"""Achieved frames per second are counted over the last this many seconds of presentation."""


def media_times(n_frames: int, frame_times_s: np.ndarray | None, base_fps: float, mode: str) -> np.ndarray:
    """Media time (s) of each frame: acquisition times in scanner mode when they are finite and
    increasing, else ``i / base_fps``."""
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    if base_fps <= 0:
        raise ValueError(f"base_fps must be positive, not {base_fps}")
    if mode == "scanner" and frame_times_s is not None and scanner_times_usable(frame_times_s, n_frames):
        times = np.asarray(frame_times_s, dtype=float)
        return times - times[0]
    return np.arange(n_frames, dtype=float) / float(base_fps)


def scanner_times_usable(frame_times_s: np.ndarray | None, n_frames: int) -> bool:
    """True when the acquisition times can time a scanner-mode playback (finite, increasing)."""
    if frame_times_s is None:
        return False
    times = np.asarray(frame_times_s, dtype=float)
    return times.shape == (n_frames,) and (
        n_frames < 2 or (bool(np.all(np.isfinite(times))) and bool(np.all(np.diff(times) > 0)))
    )


class Playback:
    """Play/pause, step, seek, speed, loop and scanner mode over ``n_frames`` frames.

    ``frame_times_s`` are the scan's acquisition times (s, NaN if unknown); ``base_fps`` is the
    frame rate of the fixed mode at speed 1x.
    """

    def __init__(self, n_frames: int, frame_times_s: np.ndarray | None = None, *, base_fps: float = 10.0,
                 speed: float = 1.0, loop: bool = True, mode: str = "fixed", every_frame: bool = False):
        if n_frames < 1:
            raise ValueError(f"a playback needs at least one frame, not {n_frames}")
        self._n = int(n_frames)
        self._frame_times = None if frame_times_s is None else np.asarray(frame_times_s, dtype=float)
        self._base_fps = float(base_fps)
        self._mode = mode
        self._set_times(media_times(self._n, self._frame_times, self._base_fps, mode))
        self._speed = _check_speed(speed)
        self.loop = bool(loop)
        self.every_frame = bool(every_frame)
        self._index = 0
        self._playing = False
        self._anchor_wall = 0.0
        self._anchor_media = 0.0
        self._presented_index: int | None = None
        self._last_presented_wall: float | None = None
        self._shown: deque[float] = deque()

    # -- read-only facts -----------------------------------------------------------------------

    @property
    def n_frames(self) -> int:
        return self._n

    @property
    def index(self) -> int:
        return self._index

    @property
    def playing(self) -> bool:
        return self._playing

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def scanner_available(self) -> bool:
        """Whether the scan's acquisition times can drive scanner mode."""
        return scanner_times_usable(self._frame_times, self._n)

    @property
    def duration_s(self) -> float:
        """Media time of one pass: the last frame's time plus one interval."""
        return self._duration

    def media_time(self, index: int | None = None) -> float:
        """Media time (s) of frame ``index`` (default: the current frame)."""
        return float(self._times[self._index if index is None else index])

    def frame_interval_s(self) -> float:
        """The nominal media interval between frames at 1x (s): the median one."""
        return self._interval

    # -- controls ------------------------------------------------------------------------------

    def play(self, now: float) -> None:
        """Start from the current frame (from the first if paused on the last frame without loop)."""
        if self._playing:
            return
        if self._index == self._n - 1 and not self.loop:
            self._index = 0
        self._playing = True
        self._reanchor(now)
        self._presented_index = self._index  # the frame paused on is already on screen
        self._shown.clear()

    def pause(self, now: float) -> None:
        self._playing = False

    def toggle(self, now: float) -> bool:
        """Play if paused, pause if playing; returns whether it now plays."""
        if self._playing:
            self.pause(now)
        else:
            self.play(now)
        return self._playing

    def seek(self, index: int, now: float) -> int:
        """Go to frame ``index`` (clamped); playing continues from there. Returns the frame."""
        self._index = min(max(int(index), 0), self._n - 1)
        self._reanchor(now)
        return self._index

    def step(self, delta: int, now: float) -> int:
        """Pause and move ``delta`` frames; wraps around with loop, else stops at the ends."""
        self.pause(now)
        target = self._index + int(delta)
        target = target % self._n if self.loop else min(max(target, 0), self._n - 1)
        return self.seek(target, now)

    def set_speed(self, speed: float, now: float) -> float:
        """Change speed (0.25x..8x) without jumping: the current frame stays."""
        self._reanchor(now, keep_position=True)
        self._speed = _check_speed(speed)
        return self._speed

    def faster(self, now: float) -> float:
        """The next speed of :data:`SPEEDS` above the current one (stays at 8x)."""
        return self.set_speed(next((s for s in SPEEDS if s > self._speed + 1e-9), MAX_SPEED), now)

    def slower(self, now: float) -> float:
        """The next speed of :data:`SPEEDS` below the current one (stays at 0.25x)."""
        return self.set_speed(next((s for s in reversed(SPEEDS) if s < self._speed - 1e-9), MIN_SPEED), now)

    def set_mode(self, mode: str, now: float) -> None:
        """``"fixed"`` (``base_fps``) or ``"scanner"`` (acquisition times)."""
        self._set_times(media_times(self._n, self._frame_times, self._base_fps, mode))
        self._mode = mode
        self._reanchor(now)

    def set_base_fps(self, fps: float, now: float) -> None:
        self._base_fps = float(fps)
        self._set_times(media_times(self._n, self._frame_times, self._base_fps, self._mode))
        self._reanchor(now)

    # -- the clock -----------------------------------------------------------------------------

    def tick(self, now: float) -> int | None:
        """The frame to show at wall time ``now`` if it differs from the current one, else None.

        Stops at the last frame unless ``loop``.
        """
        if not self._playing:
            return None
        target = self._every_frame_target(now) if self.every_frame else self._clock_target(now)
        if target is None or target == self._index:
            return None
        self._index = target
        return target

    def presented(self, index: int, now: float) -> None:
        """Tell the clock frame ``index`` is now on screen (counts towards the achieved fps)."""
        self._presented_index = int(index)
        self._last_presented_wall = now
        self._shown.append(now)
        while self._shown and now - self._shown[0] > FPS_WINDOW_S:
            self._shown.popleft()

    def achieved_fps(self, now: float) -> float | None:
        """Frames presented per second over the last :data:`FPS_WINDOW_S` (None: too few)."""
        recent = [t for t in self._shown if now - t <= FPS_WINDOW_S]
        if len(recent) < 2 or recent[-1] <= recent[0]:
            return None
        return (len(recent) - 1) / (recent[-1] - recent[0])

    @property
    def awaiting_presentation(self) -> bool:
        """True when "show every frame" waits for the current frame to be presented."""
        return self._playing and self.every_frame and self._presented_index != self._index

    def next_due(self, now: float) -> float | None:
        """Wall seconds until the next frame is due (0 if overdue), or None when paused."""
        if not self._playing:
            return None
        if self.every_frame:
            base = self._last_presented_wall if self._last_presented_wall is not None else now
            return max(0.0, base + self._interval_after(self._index) / self._speed - now)
        within = self._within(self._position(now))
        following = float(self._times[self._index + 1]) if self._index + 1 < self._n else self.duration_s
        return max(0.0, (following - within) / self._speed)

    # -- internals -----------------------------------------------------------------------------

    def _reanchor(self, now: float, keep_position: bool = False) -> None:
        """Restart the clock at ``now`` from the current frame, or (``keep_position``, while
        playing) from the media position reached so far, so a speed change does not jump."""
        start = float(self._times[self._index])
        if keep_position and self._playing:
            reached = self._within(self._position(now))
            start = reached if self._index_at(reached) == self._index else start
        self._anchor_wall = now
        self._anchor_media = start
        self._last_presented_wall = now

    def _set_times(self, times: np.ndarray) -> None:
        self._times = times
        self._interval = float(np.median(np.diff(times))) if self._n > 1 else 1.0 / self._base_fps
        self._duration = float(times[-1] + self._interval)

    def _interval_after(self, index: int) -> float:
        if index + 1 < self._n:
            return float(self._times[index + 1] - self._times[index])
        return self._interval

    def _position(self, now: float) -> float:
        return self._anchor_media + max(0.0, now - self._anchor_wall) * self._speed

    def _within(self, position: float) -> float:
        """A media position folded into one pass (with loop) or clamped to it."""
        duration = self.duration_s
        return math.fmod(position, duration) if self.loop else min(position, duration)

    def _clock_target(self, now: float) -> int | None:
        position = self._position(now)
        if position >= self.duration_s and not self.loop:
            self._playing = False
            return self._n - 1
        return self._index_at(self._within(position))

    def _index_at(self, media_time: float) -> int:
        """The last frame whose media time has been reached (1 ns tolerance for rounding)."""
        target = int(np.searchsorted(self._times, media_time + 1e-9, side="right") - 1)
        return min(max(target, 0), self._n - 1)

    def _every_frame_target(self, now: float) -> int | None:
        if self._presented_index != self._index:
            return None
        base = self._last_presented_wall if self._last_presented_wall is not None else now
        if now < base + self._interval_after(self._index) / self._speed:
            return None
        if self._index + 1 < self._n:
            return self._index + 1
        if self.loop:
            return 0
        self._playing = False
        return None


def _check_speed(speed: float) -> float:
    speed = float(speed)
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise ValueError(f"speed {speed:g}x is outside {MIN_SPEED:g}x..{MAX_SPEED:g}x")
    return speed
