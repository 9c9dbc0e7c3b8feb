"""Background work (utmr.gui.workers): tasks with progress and cancel; the latest-wins live chain."""

import threading
import time

import numpy as np

from utmr.errors import UtmrError
from utmr.gui.latest import ChainRequest
from utmr.gui.workers import LiveChain, Task


def request(seq, frame=0):
    return ChainRequest(seq, 1, frame, np.zeros((4, 4), np.uint8), (1.0, 1.0), None)


def test_task_reports_progress_and_its_result_in_the_gui_thread(qtbot):
    gui_thread = threading.get_ident()
    seen = []

    def job(progress, cancelled):
        for i in range(3):
            progress(i + 1, 3)
        return threading.get_ident()

    task = Task(job)
    task.progress.connect(lambda done, total: seen.append((done, total, threading.get_ident())))
    with qtbot.waitSignal(task.succeeded, timeout=5000) as blocker:
        task.start()
    assert blocker.args[0] != gui_thread  # the job ran elsewhere
    qtbot.waitUntil(lambda: len(seen) == 3)
    assert [(d, t) for d, t, _ in seen] == [(1, 3), (2, 3), (3, 3)]
    assert all(thread == gui_thread for _, _, thread in seen)
    task.wait()


def test_task_cancel_stops_the_job(qtbot):
    started = threading.Event()

    def job(progress, cancelled):
        started.set()
        while not cancelled():
            time.sleep(0.005)
        raise UtmrError("stopped")

    task = Task(job)
    failed = []
    task.failed.connect(failed.append)
    task.start()
    assert started.wait(5)
    with qtbot.waitSignal(task.cancelled, timeout=5000):
        task.cancel()
    assert failed == []
    task.wait()


def test_task_failure_message_names_the_problem(qtbot):
    task = Task(lambda progress, cancelled: (_ for _ in ()).throw(UtmrError("scan.dcm: not a DICOM file")))
    with qtbot.waitSignal(task.failed, timeout=5000) as blocker:
        task.start()
    assert blocker.args == ["scan.dcm: not a DICOM file"]
    unexpected = Task(lambda progress, cancelled: 1 / 0, "reading")
    with qtbot.waitSignal(unexpected.failed, timeout=5000) as blocker:
        unexpected.start()
    assert blocker.args[0].startswith("reading failed: ZeroDivisionError")
    task.wait()
    unexpected.wait()


def test_live_chain_runs_only_the_latest_request(qtbot):
    release = threading.Event()
    ran = []

    def runner(req):
        ran.append(req.seq)
        if req.seq == 1:
            release.wait(5)  # the first run is slow: requests 2..5 arrive meanwhile
        return req.seq * 10

    live = LiveChain(runner)
    replies = []
    live.reply.connect(replies.append)
    live.submit(request(1))
    qtbot.waitUntil(lambda: ran == [1])
    for seq in (2, 3, 4, 5):
        live.submit(request(seq))
    assert not live.idle()
    release.set()
    qtbot.waitUntil(lambda: len(replies) == 2)
    qtbot.waitUntil(live.idle)
    assert ran == [1, 5]
    assert [r.request.seq for r in replies] == [1, 5]
    assert [r.result for r in replies] == [10, 50]
    assert live.replaced == 3
    live.stop()


def test_live_chain_reports_errors_and_keeps_serving(qtbot):
    def runner(req):
        if req.seq == 1:
            raise ValueError("bad frame")
        return "ok"

    live = LiveChain(runner)
    replies = []
    live.reply.connect(replies.append)
    live.submit(request(1))
    qtbot.waitUntil(lambda: len(replies) == 1)
    live.submit(request(2))
    qtbot.waitUntil(lambda: len(replies) == 2)
    assert replies[0].error == "ValueError: bad frame" and replies[0].result is None
    assert replies[1].error is None and replies[1].result == "ok"
    live.stop()


def test_live_chain_stop_ends_the_thread(qtbot):
    live = LiveChain(lambda req: None)
    live.stop()
    assert live._thread.isFinished()
