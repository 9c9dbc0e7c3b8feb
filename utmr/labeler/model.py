"""The labelling model (no Qt): a truth points file being edited, frame by frame.

:class:`LabelModel` holds the :class:`~utmr.points.PointsFile` (kind truth), the current frame,
the selected point, undo/redo history and the autosave hook. Points are ``[x, y]`` pixels of the
native matrix (x = column, y = row, centre of the top-left pixel at ``(0.0, 0.0)``); a point must
lie on the image, ``-0.5 <= x <= width - 0.5`` and ``-0.5 <= y <= height - 0.5``.

Every point records where it came from, in the frame's ``"origin"`` list (aligned with
``points``; readers that do not know the key ignore it): ``"hand"`` (placed by the labeller),
``"predicted"`` (taken from the processing chain) or ``"edited"`` (predicted, then moved). A
predicted point stays *unconfirmed* (frame key ``"confirmed"``, a list of booleans written only
while some point is unconfirmed) until the labeller confirms the frame or moves the point.

A frame is in one of four states (:meth:`LabelModel.frame_state`):
``"unlabelled"`` (nobody has looked at it: ``"status": "unlabelled"`` in the file, no points),
``"unconfirmed"`` (holds predicted points not yet confirmed; the file keeps the frame
``"unlabelled"`` so comparisons skip it), ``"empty"`` (checked, nothing there) and
``"labelled"`` (checked, with points).

Every change is one undo step and, with autosave on and a path set, is written at once with
:func:`utmr.points.save_points` (atomic: temporary file, fsync, rename). Without a path, every
change goes to the scan's recovery file instead, when there is one (:mod:`utmr.labeler.recovery`),
until :meth:`LabelModel.save_as` chooses a file and deletes it. Listeners registered with
:meth:`LabelModel.add_listener` are called as ``listener(event, frame)`` with ``event`` one of
``"frame"`` (current frame changed), ``"points"`` (a frame's points or state changed),
``"selection"``, ``"saved"``, ``"recovery_saved"`` and ``"save_error"`` (see
:attr:`LabelModel.save_error`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from utmr.errors import UtmrError
from utmr.labeler import recovery
from utmr.points import (
    UNLABELLED,
    FramePoints,
    PointsFile,
    check_matches_scan,
    empty_points_for_scan,
    load_points,
    save_points,
)

HAND = "hand"
PREDICTED = "predicted"
EDITED = "edited"
ORIGINS = (HAND, PREDICTED, EDITED)
ORIGIN_KEY = "origin"
CONFIRMED_KEY = "confirmed"

STATE_UNLABELLED = "unlabelled"
STATE_UNCONFIRMED = "unconfirmed"
STATE_EMPTY = "empty"
STATE_LABELLED = "labelled"
FRAME_STATES = (STATE_UNLABELLED, STATE_UNCONFIRMED, STATE_EMPTY, STATE_LABELLED)

HISTORY_LIMIT = 2000
MERGE_DISTANCE_PX = 2.0

Predictor = Callable[[int], np.ndarray]
Listener = Callable[[str, int], None]


class LabelError(UtmrError):
    """A labelling action or file the labeller refuses; the message says which and why."""


@dataclass(frozen=True)
class FrameSnapshot:
    """Everything an edit can change in one frame: points, origins, confirmations, status."""

    points: np.ndarray
    origin: tuple[str, ...]
    confirmed: tuple[bool, ...]
    status: str | None


@dataclass(frozen=True)
class Change:
    """One undo step: a frame's state before and after, and the selection around it."""

    frame: int
    before: FrameSnapshot
    after: FrameSnapshot
    description: str
    selection_before: int | None
    selection_after: int | None


def read_origins(frame: FramePoints, source: str = "<memory>") -> tuple[list[str], list[bool]]:
    """The ``origin`` and ``confirmed`` lists of ``frame`` (defaults: all hand, all confirmed).

    Raises :class:`LabelError` naming ``source`` and the frame if they are malformed.
    """
    k = len(frame.points)
    where = f"{source}: frames[{frame.frame}]"
    origin = frame.extra.get(ORIGIN_KEY)
    if origin is None:
        origin = [HAND] * k
    elif not isinstance(origin, list) or len(origin) != k or any(o not in ORIGINS for o in origin):
        raise LabelError(
            f"{where}.{ORIGIN_KEY}: expected a list of {k} values among {', '.join(ORIGINS)} "
            f"(one per point), found {origin!r:.60}"
        )
    confirmed = frame.extra.get(CONFIRMED_KEY)
    if confirmed is None:
        confirmed = [True] * k
    elif not isinstance(confirmed, list) or len(confirmed) != k or any(not isinstance(c, bool) for c in confirmed):
        raise LabelError(
            f"{where}.{CONFIRMED_KEY}: expected a list of {k} booleans (one per point), found {confirmed!r:.60}"
        )
    return list(origin), list(confirmed)


def resume_frame(points: PointsFile) -> int:
    """The frame to continue labelling at: the first unlabelled frame after the last labelled
    one, else the first unlabelled frame, else the last labelled frame (0 for a new file)."""
    labelled = [f.frame for f in points.frames if f.labelled]
    unlabelled = [f.frame for f in points.frames if not f.labelled]
    if not labelled:
        return 0
    after = [i for i in unlabelled if i > labelled[-1]]
    if after:
        return after[0]
    if unlabelled:
        return unlabelled[0]
    return labelled[-1]


class LabelModel:
    """A truth points file under edit (see the module docstring).

    ``points``: a :class:`PointsFile` of kind truth (validated; its ``origin``/``confirmed``
    keys are checked). ``path``: the file autosave writes (None until :meth:`save_as`).
    ``recovery_path``: while ``path`` is None, every change is written there (None: nowhere).
    ``predict(frame_index) -> (k, 2)`` supplies pre-label points. ``frame``: where to start
    (default :func:`resume_frame`).
    """

    def __init__(
        self,
        points: PointsFile,
        *,
        path: str | os.PathLike | None = None,
        recovery_path: str | os.PathLike | None = None,
        autosave: bool = True,
        predict: Predictor | None = None,
        frame: int | None = None,
    ):
        origin_file = path if path is not None else recovery_path
        source = str(origin_file) if origin_file is not None else f"points for {points.scan!r}"
        if points.kind != "truth":
            raise LabelError(f"{source}: kind is {points.kind!r}; the labeller edits truth files only")
        if points.n_frames == 0:
            raise LabelError(f"{source}: has no frames")
        for f in points.frames:
            read_origins(f, source)
        self.points = points
        self.path: Path | None = Path(path) if path is not None else None
        self.recovery_path: Path | None = Path(recovery_path) if recovery_path is not None else None
        self.autosave = bool(autosave)
        self.predict = predict
        self.dirty = False
        self.save_error: str | None = None
        self._frame = resume_frame(points) if frame is None else self._checked_frame(frame)
        self._selected: int | None = None
        self._undo: list[Change] = []
        self._redo: list[Change] = []
        self._group: tuple[int, FrameSnapshot, str, int | None] | None = None
        self._listeners: list[Listener] = []

    # -----------------------------------------------------------------------------------------
    # Opening

    @classmethod
    def for_scan(
        cls,
        scan,
        path: str | os.PathLike | None = None,
        *,
        recovery_path: str | os.PathLike | None = None,
        autosave: bool = True,
        predict: Predictor | None = None,
    ) -> "LabelModel":
        """Continue the truth file at ``path`` for ``scan`` (checked against it), or start a new
        one (written at once when ``path`` is given, so an unwritable place fails now; without
        it, changes go to ``recovery_path``)."""
        if path is not None and Path(path).exists():
            points = load_points(path)
            check_matches_scan(points, scan, path)
            return cls(points, path=path, autosave=autosave, predict=predict)
        model = cls(
            empty_points_for_scan(scan, "truth"), path=path, recovery_path=None if path else recovery_path,
            autosave=autosave, predict=predict,
        )
        if path is not None:
            model.save()
        return model

    @classmethod
    def from_recovery(
        cls, scan, recovery_path: str | os.PathLike, *, autosave: bool = True, predict: Predictor | None = None
    ) -> "LabelModel":
        """Continue the unsaved labels of ``scan`` in its recovery file (no labels file yet, so
        they count as unsaved). Raises :class:`UtmrError` naming the file if it is unreadable."""
        points = recovery.load_recovery(recovery_path, scan)
        model = cls(points, recovery_path=recovery_path, autosave=autosave, predict=predict)
        model.dirty = True
        return model

    # -----------------------------------------------------------------------------------------
    # Listeners

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(event, frame)`` after every change (events in the module docstring)."""
        self._listeners.append(listener)

    def remove_listener(self, listener: Listener) -> None:
        self._listeners.remove(listener)

    def _emit(self, event: str, frame: int) -> None:
        for listener in list(self._listeners):
            listener(event, frame)

    # -----------------------------------------------------------------------------------------
    # Reading

    @property
    def n_frames(self) -> int:
        return self.points.n_frames

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return tuple(int(v) for v in self.points.image_size)

    @property
    def frame(self) -> int:
        """The current frame index."""
        return self._frame

    @property
    def selected(self) -> int | None:
        """Index of the selected point in the current frame, or None."""
        return self._selected

    def _checked_frame(self, frame: int) -> int:
        if not (isinstance(frame, (int, np.integer)) and 0 <= int(frame) < self.n_frames):
            raise LabelError(f"frame {frame!r} is out of range 0..{self.n_frames - 1}")
        return int(frame)

    def _index(self, frame: int | None) -> int:
        return self._frame if frame is None else self._checked_frame(frame)

    def frame_points(self, frame: int | None = None) -> np.ndarray:
        """``(k, 2)`` [x, y] points of ``frame`` (default: current), a copy."""
        return self.points.frames[self._index(frame)].points.copy()

    def origins(self, frame: int | None = None) -> list[str]:
        """Origin of each point of ``frame``: ``"hand"``, ``"predicted"`` or ``"edited"``."""
        return read_origins(self.points.frames[self._index(frame)])[0]

    def confirmed(self, frame: int | None = None) -> list[bool]:
        """Whether each point of ``frame`` is confirmed (hand points always are)."""
        return read_origins(self.points.frames[self._index(frame)])[1]

    def frame_state(self, frame: int | None = None) -> str:
        """``"unlabelled"``, ``"unconfirmed"``, ``"empty"`` or ``"labelled"`` (module docstring)."""
        f = self.points.frames[self._index(frame)]
        if not all(read_origins(f)[1]):
            return STATE_UNCONFIRMED
        if f.status == UNLABELLED:
            return STATE_UNLABELLED
        return STATE_LABELLED if len(f.points) else STATE_EMPTY

    def frame_states(self) -> list[str]:
        return [self.frame_state(i) for i in range(self.n_frames)]

    def n_checked(self) -> int:
        """Frames checked by the labeller (states empty or labelled)."""
        return sum(s in (STATE_EMPTY, STATE_LABELLED) for s in self.frame_states())

    def nearest_point(self, x: float, y: float, max_distance_px: float) -> int | None:
        """Index of the current frame's point nearest ``(x, y)`` within ``max_distance_px``."""
        pts = self.points.frames[self._frame].points
        if not len(pts):
            return None
        d = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
        j = int(np.argmin(d))
        return j if d[j] <= max_distance_px else None

    def inside(self, x: float, y: float) -> bool:
        """True if ``(x, y)`` lies on the image (pixel edges included)."""
        width, height = self.image_size
        return (
            math.isfinite(x) and math.isfinite(y) and -0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5
        )

    def _clamp(self, x: float, y: float) -> tuple[float, float]:
        width, height = self.image_size
        return float(min(max(x, -0.5), width - 0.5)), float(min(max(y, -0.5), height - 0.5))

    # -----------------------------------------------------------------------------------------
    # Navigation and selection

    def go_to(self, frame: int) -> None:
        """Make ``frame`` current (clears the selection)."""
        frame = self._checked_frame(frame)
        self._end_open_group()
        if frame != self._frame:
            self._frame = frame
            self._selected = None
            self._emit("frame", frame)

    def next_frame(self) -> None:
        self.go_to(min(self._frame + 1, self.n_frames - 1))

    def previous_frame(self) -> None:
        self.go_to(max(self._frame - 1, 0))

    def next_unlabelled(self) -> int | None:
        """The next frame after the current one (wrapping) that is not checked, or None."""
        states = self.frame_states()
        for step in range(1, self.n_frames + 1):
            i = (self._frame + step) % self.n_frames
            if states[i] in (STATE_UNLABELLED, STATE_UNCONFIRMED):
                return i
        return None

    def select(self, index: int | None) -> None:
        """Select point ``index`` of the current frame (None: nothing)."""
        if index is not None and not 0 <= index < len(self.points.frames[self._frame].points):
            raise LabelError(f"frame {self._frame} has no point {index}")
        if index != self._selected:
            self._selected = index
            self._emit("selection", self._frame)

    # -----------------------------------------------------------------------------------------
    # Edits

    def _snapshot(self, frame: int) -> FrameSnapshot:
        f = self.points.frames[frame]
        origin, confirmed = read_origins(f)
        return FrameSnapshot(f.points.copy(), tuple(origin), tuple(confirmed), f.status)

    def _write(self, frame: int, snap: FrameSnapshot) -> None:
        f = self.points.frames[frame]
        f.points = np.asarray(snap.points, dtype=np.float64).reshape(-1, 2).copy()
        f.status = snap.status
        if len(snap.origin):
            f.extra[ORIGIN_KEY] = list(snap.origin)
        else:
            f.extra.pop(ORIGIN_KEY, None)
        if not all(snap.confirmed):
            f.extra[CONFIRMED_KEY] = list(snap.confirmed)
        else:
            f.extra.pop(CONFIRMED_KEY, None)

    def _apply(self, after: FrameSnapshot, description: str, selection: int | None) -> None:
        frame = self._frame
        before = self._snapshot(frame)
        if _same(before, after):
            return
        selection_before = self._selected
        self._write(frame, after)
        self._selected = selection
        if self._group is None:
            self._record(Change(frame, before, after, description, selection_before, selection))
        self._emit("points", frame)
        if self._group is None:
            self._changed()

    def _record(self, change: Change) -> None:
        self._undo.append(change)
        del self._undo[:-HISTORY_LIMIT]
        self._redo.clear()

    def add_point(self, x: float, y: float, origin: str = HAND) -> int:
        """Add a point at image ``(x, y)`` to the current frame and select it; returns its index."""
        if origin not in ORIGINS:
            raise LabelError(f"origin must be one of {', '.join(ORIGINS)}, not {origin!r}")
        if not self.inside(x, y):
            width, height = self.image_size
            raise LabelError(f"point ({x}, {y}) is outside the {width} x {height} image")
        s = self._snapshot(self._frame)
        points = np.vstack([s.points, [[float(x), float(y)]]])
        confirmed = s.confirmed + (origin != PREDICTED,)
        after = FrameSnapshot(points, s.origin + (origin,), confirmed, _status_after_edit(confirmed))
        self._apply(after, "add point", len(points) - 1)
        return len(points) - 1

    def move_point(self, index: int, x: float, y: float) -> None:
        """Move point ``index`` of the current frame to ``(x, y)`` (clamped to the image).

        A predicted point becomes ``"edited"`` and confirmed.
        """
        s = self._snapshot(self._frame)
        self._check_index(index, s)
        points = s.points.copy()
        points[index] = self._clamp(float(x), float(y))
        origin = list(s.origin)
        if origin[index] == PREDICTED:
            origin[index] = EDITED
        confirmed = list(s.confirmed)
        confirmed[index] = True
        after = FrameSnapshot(points, tuple(origin), tuple(confirmed), _status_after_edit(confirmed))
        self._apply(after, "move point", index)

    def delete_point(self, index: int) -> None:
        """Delete point ``index`` of the current frame (the frame counts as checked)."""
        s = self._snapshot(self._frame)
        self._check_index(index, s)
        keep = [j for j in range(len(s.points)) if j != index]
        points = s.points[keep].reshape(-1, 2)
        confirmed = tuple(s.confirmed[j] for j in keep)
        after = FrameSnapshot(points, tuple(s.origin[j] for j in keep), confirmed, _status_after_edit(confirmed))
        selection = None
        if self._selected is not None and self._selected != index:
            selection = self._selected - (self._selected > index)
        self._apply(after, "delete point", selection)

    def delete_selected(self) -> bool:
        """Delete the selected point; False if nothing is selected."""
        if self._selected is None:
            return False
        self.delete_point(self._selected)
        return True

    def copy_from_previous(self) -> int:
        """Replace the current frame's points with the previous frame's confirmed points (as hand
        points: the labeller places them by copying). Returns how many were copied."""
        if self._frame == 0:
            raise LabelError("frame 0 has no previous frame to copy points from")
        prev = self._snapshot(self._frame - 1)
        keep = [j for j, c in enumerate(prev.confirmed) if c]
        if not keep:
            raise LabelError(f"frame {self._frame - 1} has no confirmed points to copy")
        points = prev.points[keep]
        after = FrameSnapshot(points, (HAND,) * len(keep), (True,) * len(keep), None)
        self._apply(after, "copy points from previous frame", None)
        return len(keep)

    def mark_empty(self) -> None:
        """Mark the current frame as checked with nothing in it (removes its points)."""
        self._apply(FrameSnapshot(np.zeros((0, 2)), (), (), None), "mark frame empty", None)

    def confirm_frame(self) -> None:
        """Accept the current frame as shown: confirm predicted points, mark it checked."""
        s = self._snapshot(self._frame)
        after = FrameSnapshot(s.points, s.origin, (True,) * len(s.points), None)
        self._apply(after, "confirm frame", self._selected)

    def reset_frame(self) -> None:
        """Return the current frame to unlabelled (no points, not checked)."""
        self._apply(FrameSnapshot(np.zeros((0, 2)), (), (), UNLABELLED), "reset frame", None)

    def pre_label(self, predict: Predictor | None = None) -> int:
        """Add the predictor's points for the current frame as unconfirmed ``"predicted"`` points.

        Earlier unconfirmed predictions are replaced; predictions off the image or within
        2 px of a confirmed point are dropped. Returns the number of points added.
        """
        predict = predict or self.predict
        if predict is None:
            raise LabelError("no predictor: load a processing-chain preset to pre-label")
        raw = np.asarray(predict(self._frame), dtype=np.float64)
        if raw.size == 0:
            raw = np.zeros((0, 2))
        if raw.ndim != 2 or raw.shape[1] != 2:
            raise LabelError(f"pre-label: the predictor returned shape {raw.shape}, expected (k, 2) [x, y]")
        s = self._snapshot(self._frame)
        keep = [j for j, c in enumerate(s.confirmed) if c]
        points = s.points[keep].reshape(-1, 2)
        added = []
        for x, y in raw:
            if not self.inside(x, y):
                continue
            if len(points) and np.min(np.hypot(points[:, 0] - x, points[:, 1] - y)) <= MERGE_DISTANCE_PX:
                continue
            added.append((x, y))
        origin = tuple(s.origin[j] for j in keep) + (PREDICTED,) * len(added)
        confirmed = (True,) * len(keep) + (False,) * len(added)
        new_points = np.vstack([points, np.array(added, dtype=np.float64).reshape(-1, 2)])
        status = UNLABELLED if added else s.status
        self._apply(FrameSnapshot(new_points, origin, confirmed, status), "pre-label", None)
        return len(added)

    def _check_index(self, index: int, snap: FrameSnapshot) -> None:
        if not (isinstance(index, (int, np.integer)) and 0 <= index < len(snap.points)):
            raise LabelError(f"frame {self._frame} has no point {index!r}")

    # -----------------------------------------------------------------------------------------
    # Grouping (a drag is one undo step and one save)

    def begin_group(self, description: str) -> None:
        """Start a group of edits on the current frame that undo as one step (e.g. a drag)."""
        self._end_open_group()
        self._group = (self._frame, self._snapshot(self._frame), description, self._selected)

    def end_group(self) -> None:
        """Close the group: record one undo step and save, if anything changed."""
        if self._group is None:
            return
        frame, before, description, selection_before = self._group
        self._group = None
        after = self._snapshot(frame)
        if not _same(before, after):
            self._record(Change(frame, before, after, description, selection_before, self._selected))
            self._changed()

    def _end_open_group(self) -> None:
        if self._group is not None:
            self.end_group()

    # -----------------------------------------------------------------------------------------
    # Undo / redo

    def can_undo(self) -> bool:
        return bool(self._undo)

    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo_description(self) -> str | None:
        return self._undo[-1].description if self._undo else None

    def redo_description(self) -> str | None:
        return self._redo[-1].description if self._redo else None

    def undo(self) -> bool:
        """Undo the last change (going to its frame); False if there is nothing to undo."""
        self._end_open_group()
        if not self._undo:
            return False
        change = self._undo.pop()
        self._redo.append(change)
        self._restore(change.frame, change.before, change.selection_before)
        return True

    def redo(self) -> bool:
        """Redo the last undone change; False if there is nothing to redo."""
        self._end_open_group()
        if not self._redo:
            return False
        change = self._redo.pop()
        self._undo.append(change)
        self._restore(change.frame, change.after, change.selection_after)
        return True

    def _restore(self, frame: int, snap: FrameSnapshot, selection: int | None) -> None:
        self._write(frame, snap)
        if frame != self._frame:
            self._frame = frame
            self._emit("frame", frame)
        self._selected = selection if selection is not None and selection < len(snap.points) else None
        self._emit("points", frame)
        self._changed()

    # -----------------------------------------------------------------------------------------
    # Saving

    def _changed(self) -> None:
        self.dirty = True
        if self.path is None:
            if self.recovery_path is not None:
                self._save_recovery()
        elif self.autosave:
            self._autosave()

    def _autosave(self) -> None:
        try:
            self.save()
        except (UtmrError, OSError) as error:
            self.save_error = f"autosave to {self.path} failed: {error}"
            self._emit("save_error", self._frame)

    def _save_recovery(self) -> None:
        try:
            save_points(self.points, self.recovery_path, force=True)
        except (UtmrError, OSError) as error:
            self.save_error = f"autosave to the recovery file {self.recovery_path} failed: {error}"
            self._emit("save_error", self._frame)
            return
        self.save_error = None
        self._emit("recovery_saved", self._frame)

    def discard_recovery(self) -> None:
        """Delete the recovery file (the labeller discards these labels); later changes go there again."""
        recovery.discard(self.recovery_path)

    def save(self) -> Path:
        """Write the file to :attr:`path` (atomically, replacing it). Raises on failure."""
        if self.path is None:
            raise LabelError("no file to save to yet: use Save As")
        path = save_points(self.points, self.path, force=True)
        self.dirty = False
        self.save_error = None
        self._emit("saved", self._frame)
        return path

    def save_as(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write to a new ``path`` (refused if it exists, unless ``force``) and autosave there;
        the recovery file, if any, is deleted."""
        target = Path(path)
        save_points(self.points, target, force=force)
        self.path = target
        self.dirty = False
        self.save_error = None
        recovery.discard(self.recovery_path)
        self.recovery_path = None
        self._emit("saved", self._frame)
        return target

    @property
    def needs_saving(self) -> bool:
        """True if closing now would lose work (unsaved changes not covered by autosave)."""
        return self.dirty and not (self.autosave and self.path is not None and self.save_error is None)


def _status_after_edit(confirmed) -> str | None:
    """After an edit by the labeller the frame is checked, unless some point is unconfirmed."""
    return None if all(confirmed) else UNLABELLED


def _same(a: FrameSnapshot, b: FrameSnapshot) -> bool:
    return (
        a.points.shape == b.points.shape
        and bool(np.array_equal(a.points, b.points))
        and a.origin == b.origin
        and a.confirmed == b.confirmed
        and a.status == b.status
    )
