"""Background work for the workbench: the GUI thread only draws.

:class:`Task` runs one job (reading a scan, converting, running the chain over a scan, writing a
video) in a :class:`QThread`, reports ``progress(done, total)`` and can be cancelled; the job is
a plain function ``job(progress, cancelled)`` from the Qt-free modules.

:class:`LiveChain` runs the chain on the frame the player shows. It holds one waiting request
(:class:`~utmr.gui.latest.LatestSlot`): a newer request replaces one not yet started, so dragging
a slider never queues up work. Each reply carries its request (frame, parameters, sequence
number) so the page can refuse a late reply (:class:`~utmr.gui.latest.ResultGate`).
"""

from __future__ import annotations

import functools
import sys
import threading
import time
import traceback
from typing import Any, Callable

from PyQt5.QtCore import QObject, QThread, pyqtSignal

from utmr.errors import UtmrError
from utmr.gui.latest import ChainReply, ChainRequest, LatestSlot

Job = Callable[[Callable[[int, int], None], Callable[[], bool]], Any]


def _end_thread(thread: QThread, stop: Callable[[], None], *_args) -> None:
    """Stop and join ``thread`` when its owner is destroyed (a window dropped without closing),
    so Qt never destroys a running thread."""
    stop()
    thread.wait(30_000)


class _JobThread(QThread):
    def __init__(self, task: "Task"):
        super().__init__(task)
        self._task = task

    def run(self) -> None:
        try:
            self._task._run_job()
        except RuntimeError:  # the Task was deleted while its job ran: nobody is left to tell
            pass


class Task(QObject):
    """One background job with progress and cancel.

    Signals: ``progress(done, total)``; then exactly one of ``succeeded(result)``,
    ``failed(message)`` (a :class:`UtmrError`'s message, or the type and text of an unexpected
    error, whose traceback goes to standard error) or ``cancelled()``; then ``finished()``.
    """

    progress = pyqtSignal(int, int)
    succeeded = pyqtSignal(object)
    failed = pyqtSignal(str)
    cancelled = pyqtSignal()
    finished = pyqtSignal()

    def __init__(self, job: Job, name: str = "task", parent: QObject | None = None):
        super().__init__(parent)
        self.name = name
        self._job = job
        self._cancel = threading.Event()
        self._thread = _JobThread(self)
        self._thread.finished.connect(self.finished)
        self.destroyed.connect(functools.partial(_end_thread, self._thread, self._cancel.set))

    def start(self) -> None:
        self._thread.start()

    def cancel(self) -> None:
        """Ask the job to stop at its next check; it reports ``cancelled()``."""
        self._cancel.set()

    def wait(self, ms: int = 30_000) -> bool:
        """Block until the job ends (for shutdown and tests); True if it ended."""
        return self._thread.wait(ms)

    def _run_job(self) -> None:
        try:
            result = self._job(self.progress.emit, self._cancel.is_set)
        except UtmrError as error:
            if self._cancel.is_set():
                self.cancelled.emit()
            else:
                self.failed.emit(str(error))
            return
        except Exception as error:  # a bug or an unexpected library error: say so, keep the GUI
            traceback.print_exc(file=sys.stderr)
            self.failed.emit(f"{self.name} failed: {type(error).__name__}: {error}")
            return
        if self._cancel.is_set():
            self.cancelled.emit()
        else:
            self.succeeded.emit(result)


class _ChainThread(QThread):
    def __init__(self, live: "LiveChain"):
        super().__init__(live)
        self._live = live

    def run(self) -> None:
        try:
            self._live._serve()
        except RuntimeError:  # the LiveChain was deleted: nobody is left to tell
            pass


class LiveChain(QObject):
    """Runs ``runner(request) -> result`` for the latest :class:`ChainRequest` in a worker thread.

    ``reply(ChainReply)`` is emitted (in the GUI thread) for each request that ran; requests
    replaced before they started never run. ``runner`` errors become ``ChainReply.error``.
    """

    reply = pyqtSignal(object)

    def __init__(self, runner: Callable[[ChainRequest], Any], parent: QObject | None = None):
        super().__init__(parent)
        self._runner = runner
        self._slot: LatestSlot[ChainRequest] = LatestSlot()
        self._thread = _ChainThread(self)
        self.destroyed.connect(functools.partial(_end_thread, self._thread, self._slot.close))
        self._thread.start()

    def submit(self, request: ChainRequest) -> None:
        """Queue ``request``, replacing any request still waiting."""
        self._slot.put(request)

    @property
    def replaced(self) -> int:
        """Requests dropped because a newer one came first."""
        return self._slot.replaced

    def idle(self) -> bool:
        """True when nothing is running or waiting (the last reply may still be on its way to
        the GUI thread's event queue)."""
        return not self._slot.busy()

    def stop(self, ms: int = 10_000) -> None:
        """Stop the worker (after the run in progress) and wait for it."""
        self._slot.close()
        self._thread.wait(ms)

    def _serve(self) -> None:
        while True:
            request = self._slot.take()
            if request is None:
                return
            start = time.perf_counter()
            try:
                result, error = self._runner(request), None
            except UtmrError as failure:
                result, error = None, str(failure)
            except Exception as failure:  # keep the live view alive; the page shows the message
                traceback.print_exc(file=sys.stderr)
                result, error = None, f"{type(failure).__name__}: {failure}"
            seconds = time.perf_counter() - start
            try:
                self.reply.emit(ChainReply(request, result, error, seconds))
            finally:
                self._slot.finish()
