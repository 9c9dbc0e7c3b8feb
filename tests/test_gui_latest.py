"""Latest-wins plumbing of the live chain (utmr.gui.latest), without Qt."""

import threading

from utmr.gui.latest import LatestSlot, ResultGate


def test_a_newer_request_replaces_the_waiting_one():
    slot = LatestSlot()
    assert slot.put("a") is None
    assert slot.put("b") == "a"
    assert slot.replaced == 1
    assert slot.take(timeout=0) == "b"
    assert not slot.pending()
    assert slot.take(timeout=0.01) is None


def test_take_waits_for_a_put_from_another_thread():
    slot = LatestSlot()
    got = []
    worker = threading.Thread(target=lambda: got.append(slot.take(timeout=5)))
    worker.start()
    slot.put(42)
    worker.join(5)
    assert got == [42]


def test_close_wakes_the_worker_with_none():
    slot = LatestSlot()
    got = []
    worker = threading.Thread(target=lambda: got.append(slot.take()))
    worker.start()
    slot.close()
    worker.join(5)
    assert got == [None]
    slot.put("late")
    assert slot.take(timeout=0) is None


def test_gate_refuses_results_older_than_the_one_shown():
    gate = ResultGate()
    first, second, third = gate.issue(), gate.issue(), gate.issue()
    assert first < second < third
    assert gate.accept(second)
    assert not gate.accept(first)  # computed before the one on screen: late, refused
    assert not gate.accept(second)  # shown already
    assert gate.accept(third)


def test_invalidate_refuses_everything_issued_before():
    gate = ResultGate()
    old = gate.issue()
    gate.invalidate()  # e.g. another scan was opened
    assert not gate.accept(old)
    assert gate.accept(gate.issue())


def test_busy_until_the_taker_finishes():
    slot = LatestSlot()
    assert not slot.busy()
    slot.put("a")
    assert slot.busy() and slot.pending()
    assert slot.take(timeout=0) == "a"
    assert slot.busy() and not slot.pending()  # taken, still being worked on
    slot.finish()
    assert not slot.busy()


def test_take_times_out_with_none_and_keeps_serving():
    slot = LatestSlot()
    assert slot.take(timeout=0.01) is None
    slot.put("b")
    assert slot.take(timeout=0.01) == "b"
