"""The labelling model: edits, origins, frame states, undo/redo, autosave, file round trip,
refusals, and crash safety of the autosave (a process killed while saving)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from utmr.labeler.model import (
    EDITED,
    HAND,
    PREDICTED,
    LabelError,
    LabelModel,
    resume_frame,
)
from utmr.points import PointsFileError, empty_points_for_scan, load_points, save_points
from utmr.scan import Scan


def make_scan(n=5, rows=40, cols=60):
    frames = np.random.default_rng(0).uniform(0, 100, (n, rows, cols)).astype(np.float32)
    return Scan.from_arrays(frames, pixel_spacing_mm=(0.8, 1.2), name="test-scan")


@pytest.fixture
def scan():
    return make_scan()


@pytest.fixture
def model(scan, tmp_path):
    return LabelModel.for_scan(scan, tmp_path / "truth.json")


def test_new_file_is_written_at_once_all_unlabelled(scan, tmp_path):
    path = tmp_path / "truth.json"
    model = LabelModel.for_scan(scan, path)
    loaded = load_points(path)
    assert loaded.kind == "truth" and loaded.n_frames == 5
    assert all(f.status == "unlabelled" for f in loaded.frames)
    assert model.frame == 0
    assert model.frame_states() == ["unlabelled"] * 5


def test_add_move_delete_with_autosave(model):
    j = model.add_point(10.25, 20.75)
    assert j == 0 and model.selected == 0
    on_disk = load_points(model.path)
    assert on_disk.frames[0].points.tolist() == [[10.25, 20.75]]
    assert on_disk.frames[0].status is None
    assert on_disk.frames[0].extra["origin"] == ["hand"]
    assert model.frame_state() == "labelled"
    model.add_point(30.0, 5.5)
    model.move_point(0, 11.5, 21.0)
    assert model.frame_points().tolist() == [[11.5, 21.0], [30.0, 5.5]]
    model.select(0)
    model.delete_selected()
    assert model.frame_points().tolist() == [[30.0, 5.5]]
    assert model.selected is None
    model.delete_point(0)
    assert model.frame_state() == "empty"
    assert load_points(model.path).frames[0].points.shape == (0, 2)
    assert load_points(model.path).frames[0].status is None
    assert not model.dirty


def test_points_outside_the_image_are_refused_and_moves_clamped(model):
    with pytest.raises(LabelError, match="outside the 60 x 40 image"):
        model.add_point(60.0, 3.0)
    model.add_point(-0.5, 39.5)
    model.move_point(0, 100.0, -7.0)
    assert model.frame_points().tolist() == [[59.5, -0.5]]
    with pytest.raises(LabelError, match="no point 3"):
        model.move_point(3, 1.0, 1.0)


def test_undo_redo_every_change_across_frames(model):
    model.add_point(1.0, 2.0)
    model.next_frame()
    model.add_point(3.0, 4.0)
    model.move_point(0, 5.0, 6.0)
    model.mark_empty()
    assert model.frame_state(1) == "empty"
    assert model.undo()  # mark empty
    assert model.frame_points(1).tolist() == [[5.0, 6.0]]
    assert model.undo()  # move
    assert model.frame_points(1).tolist() == [[3.0, 4.0]]
    model.go_to(3)
    assert model.undo()  # add on frame 1: goes back to frame 1
    assert model.frame == 1 and model.frame_state(1) == "unlabelled"
    assert model.undo()  # add on frame 0
    assert model.frame == 0 and model.frame_state(0) == "unlabelled"
    assert not model.undo()
    assert load_points(model.path).frames[0].status == "unlabelled"
    assert model.redo() and model.redo()
    assert model.frame == 1 and model.frame_points(1).tolist() == [[3.0, 4.0]]
    model.add_point(7.0, 8.0)  # a new change clears the redo history
    assert not model.can_redo()
    assert load_points(model.path).frames[1].points.tolist() == [[3.0, 4.0], [7.0, 8.0]]


def test_drag_group_is_one_undo_step_and_one_save(model):
    model.add_point(10.0, 10.0)
    saves = []
    model.add_listener(lambda event, frame: saves.append(event) if event == "saved" else None)
    model.begin_group("drag")
    for k in range(1, 6):
        model.move_point(0, 10.0 + k, 10.0)
    model.end_group()
    assert saves == ["saved"]
    assert model.frame_points().tolist() == [[15.0, 10.0]]
    model.undo()
    assert model.frame_points().tolist() == [[10.0, 10.0]]


def test_copy_from_previous_frame(model):
    with pytest.raises(LabelError, match="no previous frame"):
        model.copy_from_previous()
    model.next_frame()
    with pytest.raises(LabelError, match="frame 0 has no confirmed points"):
        model.copy_from_previous()
    model.previous_frame()
    model.add_point(1.5, 2.5)
    model.add_point(3.5, 4.5)
    model.next_frame()
    model.add_point(9.0, 9.0)
    assert model.copy_from_previous() == 2
    assert model.frame_points().tolist() == [[1.5, 2.5], [3.5, 4.5]]
    assert model.origins() == [HAND, HAND]
    assert model.frame_state() == "labelled"
    model.undo()
    assert model.frame_points().tolist() == [[9.0, 9.0]]


def test_pre_label_points_stay_unconfirmed_until_confirmed(model):
    predictions = {0: np.array([[5.0, 5.0], [20.0, 30.0], [200.0, 3.0]])}
    model.predict = lambda i: predictions.get(i, np.zeros((0, 2)))
    model.add_point(20.5, 30.5)  # a hand point next to the second prediction
    assert model.pre_label() == 1
    assert model.frame_points().tolist() == [[20.5, 30.5], [5.0, 5.0]]
    assert model.origins() == [HAND, PREDICTED]
    assert model.confirmed() == [True, False]
    assert model.frame_state() == "unconfirmed"
    doc = load_points(model.path).frames[0]
    assert doc.status == "unlabelled" and doc.extra["confirmed"] == [True, False]
    model.pre_label()  # re-running replaces the unconfirmed predictions, no duplicates
    assert len(model.frame_points()) == 2
    model.move_point(1, 6.0, 5.0)
    assert model.origins() == [HAND, EDITED]
    assert model.frame_state() == "labelled"
    assert "confirmed" not in load_points(model.path).frames[0].extra
    model.next_frame()
    predictions[1] = np.array([[1.0, 1.0]])
    model.pre_label()
    model.confirm_frame()
    assert model.origins() == [PREDICTED] and model.confirmed() == [True]
    assert model.frame_state() == "labelled"


def test_pre_label_without_predictor_or_with_bad_output(model):
    with pytest.raises(LabelError, match="no predictor"):
        model.pre_label()
    with pytest.raises(LabelError, match=r"shape \(3,\)"):
        model.pre_label(lambda i: np.array([1.0, 2.0, 3.0]))


def test_confirm_on_an_empty_unlabelled_frame_marks_it_checked(model):
    model.confirm_frame()
    assert model.frame_state() == "empty"
    model.reset_frame()
    assert model.frame_state() == "unlabelled"


def test_round_trip_and_continue_where_left(scan, model):
    model.add_point(1.0, 1.0)
    model.go_to(1)
    model.mark_empty()
    model.go_to(2)
    model.pre_label(lambda i: np.array([[4.0, 4.0]]))
    model.go_to(3)
    model.add_point(2.0, 3.0)
    again = LabelModel.for_scan(scan, model.path)
    assert again.frame == 4  # first unlabelled frame after the last labelled one
    assert again.frame_states() == ["labelled", "empty", "unconfirmed", "labelled", "unlabelled"]
    assert again.origins(2) == [PREDICTED] and again.confirmed(2) == [False]
    assert again.frame_points(3).tolist() == [[2.0, 3.0]]
    assert load_points(model.path) == again.points


def test_resume_frame_rules(scan):
    points = empty_points_for_scan(scan, "truth")
    assert resume_frame(points) == 0
    points.frames[1].status = None
    points.frames[2].status = None
    assert resume_frame(points) == 3
    for f in points.frames[1:]:
        f.status = None
    assert resume_frame(points) == 0
    points.frames[0].status = None
    assert resume_frame(points) == 4


def test_unknown_keys_survive_editing(scan, tmp_path):
    points = empty_points_for_scan(scan, "truth")
    points.frames[0].extra["tip"] = [3.0, 4.0]
    points.extra["labeller_notes"] = "kept"
    path = tmp_path / "t.json"
    save_points(points, path)
    model = LabelModel.for_scan(scan, path)
    model.add_point(5.0, 5.0)
    doc = json.loads(path.read_text())
    assert doc["frames"][0]["tip"] == [3.0, 4.0] and doc["labeller_notes"] == "kept"


def test_mismatched_or_malformed_files_are_refused(scan, tmp_path):
    other = make_scan(n=5, rows=40, cols=61)
    path = tmp_path / "other.json"
    save_points(empty_points_for_scan(other, "truth"), path)
    with pytest.raises(PointsFileError, match=r"other.json.*image_size \[61, 40\] but the scan is \[60, 40\]"):
        LabelModel.for_scan(scan, path)
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "utmr.points", "version": 1, "kind": "truth", "frames": [')
    with pytest.raises(PointsFileError, match="bad.json: not valid JSON"):
        LabelModel.for_scan(scan, bad)
    detections = empty_points_for_scan(scan, "detections")
    det_path = tmp_path / "det.json"
    save_points(detections, det_path)
    with pytest.raises(LabelError, match="det.json: kind is 'detections'"):
        LabelModel.for_scan(scan, det_path)
    odd = empty_points_for_scan(scan, "truth")
    odd.frames[2].points = np.array([[1.0, 1.0]])
    odd.frames[2].extra["origin"] = ["hand", "hand"]
    odd_path = tmp_path / "odd.json"
    save_points(odd, odd_path)
    with pytest.raises(LabelError, match=r"odd.json: frames\[2\].origin: expected a list of 1 values"):
        LabelModel.for_scan(scan, odd_path)


def test_without_path_nothing_is_written_and_closing_needs_saving(scan, tmp_path):
    model = LabelModel.for_scan(scan, None)
    model.add_point(1.0, 1.0)
    assert model.dirty and model.needs_saving
    with pytest.raises(LabelError, match="Save As"):
        model.save()
    target = tmp_path / "new.json"
    model.save_as(target)
    assert not model.needs_saving
    with pytest.raises(Exception, match="already exists"):
        model.save_as(target)
    model.add_point(2.0, 2.0)
    assert load_points(target).frames[0].points.shape == (2, 2)


def test_autosave_off_asks_and_failure_is_reported(model, tmp_path):
    model.autosave = False
    model.add_point(1.0, 1.0)
    assert model.needs_saving
    assert load_points(model.path).frames[0].status == "unlabelled"
    model.save()
    assert not model.needs_saving
    model.autosave = True
    errors = []
    model.add_listener(lambda event, frame: errors.append(model.save_error) if event == "save_error" else None)
    model.path = tmp_path / "no_such_dir_file" / "x.json"
    (tmp_path / "no_such_dir_file").write_text("a file, not a folder")
    model.add_point(2.0, 2.0)
    assert errors and "autosave to" in errors[0]
    assert model.needs_saving


CRASH_WRITER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from utmr.points import PointsFile, FramePoints, save_points
    path = sys.argv[1]
    n = 400
    version = 0
    while True:
        frames = [
            FramePoints(frame=i, source=f"f{i}", points=np.full((60, 2), float(version)), extra={"save_count": version})
            for i in range(n)
        ]
        points = PointsFile(kind="truth", scan="crash", image_size=(64, 64), pixel_spacing_mm=(1.0, 1.0),
                            frames=frames, extra={"save_count": version})
        save_points(points, path, force=True)
        version += 1
        print(version, flush=True)
    """
)


def _kill_while_saving(folder):
    """Run the writer in ``folder`` and SIGKILL it while a save has its temporary file open;
    returns the names left beside the file."""
    proc = subprocess.Popen(
        [sys.executable, "-c", CRASH_WRITER, str(folder / "big.json")], stdout=subprocess.PIPE, text=True
    )
    try:
        for _ in range(2):
            assert proc.stdout.readline()  # two complete saves
        deadline = time.monotonic() + 30
        while not list(folder.glob(".big.json.*.tmp")) and time.monotonic() < deadline:
            pass
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return [p.name for p in folder.iterdir() if p.name != "big.json"]


def test_killed_while_saving_leaves_the_previous_file_intact(tmp_path):
    for attempt in range(5):
        folder = tmp_path / f"attempt{attempt}"
        folder.mkdir()
        leftovers = _kill_while_saving(folder)
        if leftovers:
            break  # killed in the middle of a save (its temporary file is still there)
    assert leftovers, "the writer was never killed in the middle of a save"
    assert all(name.startswith(".") for name in leftovers)
    loaded = load_points(folder / "big.json")
    count = loaded.extra["save_count"]
    assert count >= 1
    assert all(f.extra["save_count"] == count for f in loaded.frames)
    assert all(np.all(f.points == count) for f in loaded.frames)
