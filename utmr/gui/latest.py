"""Latest-wins plumbing for the live chain, without Qt (so it is tested without a display).

The GUI thread puts each request (a frame and the parameters to run it with) into a
:class:`LatestSlot`; a newer request replaces one still waiting. The worker takes requests one at
a time. Each request carries a sequence number from a :class:`ResultGate`, and the GUI shows a
result only if no newer one has been shown: a late result never overwrites a newer one.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """A mailbox holding at most one item: :meth:`put` replaces what is waiting."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._closed = False
        self._running = False
        self.replaced = 0
        """How many waiting items were replaced by newer ones (never run)."""

    def put(self, item: T) -> T | None:
        """Leave ``item`` for the worker; returns the item it replaced, if any."""
        with self._cond:
            old, self._item = self._item, item
            if old is not None:
                self.replaced += 1
            self._cond.notify()
            return old

    def take(self, timeout: float | None = None) -> T | None:
        """Wait for an item and remove it; None when closed (or after ``timeout`` seconds).
        The taker is then busy with it until :meth:`finish`."""
        with self._cond:
            self._cond.wait_for(lambda: self._item is not None or self._closed, timeout)
            if self._closed or self._item is None:
                return None
            item, self._item = self._item, None
            self._running = True
            return item

    def finish(self) -> None:
        """The taker is done with the item it took."""
        with self._cond:
            self._running = False

    def pending(self) -> bool:
        """True while an item waits to be taken."""
        with self._cond:
            return self._item is not None

    def busy(self) -> bool:
        """True while an item waits or the taker works on one."""
        with self._cond:
            return self._item is not None or self._running

    def close(self) -> None:
        """Wake the worker for good: every later :meth:`take` returns None."""
        with self._cond:
            self._closed = True
            self._item = None
            self._cond.notify_all()


class ResultGate:
    """Numbers requests and decides which results may still be shown.

    ``accept(seq)`` is true for a result newer than every result shown so far (and not older
    than the last :meth:`invalidate`).
    """

    def __init__(self) -> None:
        self._counter = itertools.count(1)
        self._last_issued = 0
        self._shown = 0

    def issue(self) -> int:
        """A new, larger sequence number for a request."""
        self._last_issued = next(self._counter)
        return self._last_issued

    def accept(self, seq: int) -> bool:
        """True (and remembered as shown) if ``seq`` is newer than what is on screen."""
        if seq <= self._shown:
            return False
        self._shown = seq
        return True

    def invalidate(self) -> None:
        """Refuse every result of requests issued so far (another scan was loaded)."""
        self._shown = self._last_issued

    @property
    def shown(self) -> int:
        return self._shown


@dataclass(frozen=True, eq=False)
class ChainRequest:
    """One frame to process: ``image`` uint8 (rows, cols), ``spacing_mm`` (row, col), the
    ``params`` to use, the ``frame`` index, the ``scan_key`` of the scan it came from, the
    request's ``seq`` number, the display images to ``prepare`` in the worker (so the GUI
    thread only draws), and ``frames``, which gives any other frame's image by index (safe to
    call in the worker) for building the frame's tracking prior, or None."""

    seq: int
    scan_key: int
    frame: int
    image: np.ndarray
    spacing_mm: tuple[float, float]
    params: Any
    prepare: tuple[str, ...] = ()
    frames: Callable[[int], np.ndarray] | None = None


@dataclass(frozen=True, eq=False)
class ChainReply:
    """The answer to a :class:`ChainRequest`: the chain's ``result`` or an ``error`` message,
    and the wall ``seconds`` the run took."""

    request: ChainRequest
    result: Any = None
    error: str | None = None
    seconds: float = 0.0
