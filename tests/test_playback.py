"""The player's clock (utmr.gui.playback), with made-up wall times: no Qt, no sleeping."""

import numpy as np
import pytest

from utmr.gui.playback import SPEEDS, Playback, media_times, scanner_times_usable


def run_clock(playback, start, stop, dt, present=True):
    """Tick every ``dt`` s from ``start`` to ``stop``; returns the frames shown, in order."""
    shown = []
    t = start
    while t <= stop + 1e-12:
        frame = playback.tick(t)
        if frame is not None:
            shown.append(frame)
            if present:
                playback.presented(frame, t)
        t += dt
    return shown


def test_fixed_mode_plays_at_base_fps_times_speed():
    pb = Playback(100, base_fps=10.0)
    pb.play(0.0)
    assert pb.tick(0.05) is None
    assert pb.tick(0.1) == 1
    assert pb.tick(0.55) == 5
    pb.set_speed(2.0, 0.55)
    assert pb.tick(0.6) == 6  # 5 + 0.05 s * 2 * 10 fps
    assert pb.index == 6


def test_pause_holds_the_frame_and_play_resumes_from_it():
    pb = Playback(50, base_fps=10.0)
    pb.play(0.0)
    assert pb.tick(0.3) == 3
    pb.pause(0.3)
    assert pb.tick(5.0) is None and pb.index == 3
    pb.play(10.0)
    assert pb.tick(10.1) == 4


def test_toggle_switches_between_playing_and_paused():
    pb = Playback(5)
    assert pb.toggle(0.0) is True and pb.playing
    assert pb.toggle(0.1) is False and not pb.playing


def test_seek_and_step_clamp_without_loop_and_wrap_with_loop():
    pb = Playback(10, loop=False)
    assert pb.seek(42, 0.0) == 9
    assert pb.seek(-3, 0.0) == 0
    assert pb.step(-1, 0.0) == 0
    assert pb.step(4, 0.0) == 4
    pb.loop = True
    assert pb.step(-5, 0.0) == 9
    assert pb.step(1, 0.0) == 0


def test_step_pauses_playback():
    pb = Playback(10)
    pb.play(0.0)
    pb.step(1, 0.05)
    assert not pb.playing and pb.index == 1


def test_loop_wraps_and_no_loop_stops_on_the_last_frame():
    pb = Playback(5, base_fps=10.0, loop=True)
    pb.play(0.0)
    assert pb.tick(0.45) == 4
    assert pb.tick(0.52) == 0  # one pass is 0.5 s
    assert pb.tick(0.73) == 2
    once = Playback(5, base_fps=10.0, loop=False)
    once.play(0.0)
    assert once.tick(3.0) == 4
    assert not once.playing
    once.play(4.0)  # play again from the start after the end
    assert once.index == 0


def test_skip_mode_skips_frames_when_the_caller_is_late():
    pb = Playback(100, base_fps=20.0)
    pb.play(0.0)
    shown = run_clock(pb, 0.0, 1.0, 0.2)  # the caller only manages 5 frames a second
    assert shown == [4, 8, 12, 16, 20]


def test_every_frame_mode_waits_for_presentation_and_never_skips():
    pb = Playback(100, base_fps=20.0, every_frame=True)
    pb.play(0.0)
    assert pb.tick(0.06) == 1
    assert pb.tick(0.5) is None  # frame 1 not presented yet: no advance
    pb.presented(1, 0.5)
    assert pb.tick(0.52) is None  # due 0.05 s after presentation
    assert pb.tick(0.56) == 2
    slow = Playback(100, base_fps=20.0, every_frame=True)
    slow.play(0.0)
    assert run_clock(slow, 0.0, 1.0, 0.2) == [1, 2, 3, 4, 5]


def test_scanner_mode_uses_acquisition_times_and_speed():
    times = np.array([0.0, 0.5, 0.6, 2.0, 2.5])
    pb = Playback(5, times, base_fps=10.0, mode="scanner", loop=False)
    assert pb.scanner_available
    pb.play(0.0)
    assert pb.tick(0.45) is None
    assert pb.tick(0.55) == 1
    assert pb.tick(0.65) == 2
    assert pb.tick(1.0) is None
    pb.set_speed(4.0, 1.0)  # 1.0 media s left to frame 3 -> 0.25 wall s at 4x
    assert pb.tick(1.24) is None
    assert pb.tick(1.26) == 3


def test_scanner_mode_falls_back_to_base_fps_without_times():
    pb = Playback(4, np.full(4, np.nan), base_fps=4.0, mode="scanner")
    assert not pb.scanner_available
    assert np.allclose(pb.media_time(3), 0.75)


def test_media_times_and_usable_times():
    assert np.allclose(media_times(3, None, 2.0, "fixed"), [0.0, 0.5, 1.0])
    assert np.allclose(media_times(3, np.array([10.0, 10.5, 11.5]), 2.0, "scanner"), [0.0, 0.5, 1.5])
    assert not scanner_times_usable(np.array([0.0, 0.0, 1.0]), 3)
    assert scanner_times_usable(np.array([0.0, 0.2]), 2)
    with pytest.raises(ValueError, match="mode"):
        media_times(3, None, 2.0, "live")


def test_speed_limits_and_steps():
    pb = Playback(3)
    with pytest.raises(ValueError, match="outside"):
        pb.set_speed(16.0, 0.0)
    with pytest.raises(ValueError, match="outside"):
        pb.set_speed(0.1, 0.0)
    pb.set_speed(8.0, 0.0)
    assert pb.faster(0.0) == 8.0
    for expected in reversed(SPEEDS[:-1]):
        assert pb.slower(0.0) == expected
    assert pb.slower(0.0) == 0.25
    assert pb.faster(0.0) == 0.5


def test_achieved_fps_counts_presented_frames():
    pb = Playback(100, base_fps=25.0)
    pb.play(0.0)
    assert pb.achieved_fps(0.0) is None
    run_clock(pb, 0.0, 1.0, 0.01)
    assert pb.achieved_fps(1.0) == pytest.approx(25.0, rel=0.06)
    late = Playback(100, base_fps=25.0)
    late.play(0.0)
    run_clock(late, 0.0, 1.0, 0.1)  # a slow caller: about 10 frames a second shown
    assert late.achieved_fps(1.0) == pytest.approx(10.0, rel=0.06)


def test_next_due_tells_the_timer_when_to_come_back():
    pb = Playback(10, base_fps=10.0)
    assert pb.next_due(0.0) is None
    pb.play(0.0)
    assert pb.next_due(0.03) == pytest.approx(0.07)
    every = Playback(10, base_fps=10.0, every_frame=True)
    every.play(0.0)
    every.presented(0, 0.02)
    assert every.next_due(0.05) == pytest.approx(0.07)


def test_refuses_an_empty_scan():
    with pytest.raises(ValueError, match="at least one frame"):
        Playback(0)


def test_awaiting_presentation_only_in_every_frame_mode():
    pb = Playback(10, base_fps=10.0, every_frame=True)
    pb.play(0.0)
    assert not pb.awaiting_presentation  # the paused-on frame counts as shown
    assert pb.tick(0.2) == 1
    assert pb.awaiting_presentation
    pb.presented(1, 0.21)
    assert not pb.awaiting_presentation
    skip = Playback(10, base_fps=10.0)
    skip.play(0.0)
    skip.tick(0.2)
    assert not skip.awaiting_presentation
