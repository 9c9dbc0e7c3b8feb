"""The parameter search: it moves a deliberately bad start to the region known to be good on a
small synthetic problem, is deterministic, respects its budget, cancels, and refuses bad input;
``utmr tune`` from the command line."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from utmr.cli import main
from utmr.pipeline import Params, load_preset, save_preset
from utmr.pipeline.chain import Cancelled, Chain
from utmr.pipeline.tuning import DETECTION_STAGES, Objective, TuneCase, search_dims, tune
from utmr.points import FramePoints, PointsFile, PointsFileError, empty_points_for_scan, save_points
from utmr.scan import Scan, read_scan

SHAPE = (140, 100)
# Marker-like dots (y px, depth in gray levels below the tube's 200) of decreasing depth, and
# three dark streaks along the tube (y px, x offset px; 1 x 4 px sigma) that are not markers.
DOTS = [(25.0, 150.0), (40.0, 120.0), (55.0, 95.0), (70.0, 75.0)]
STREAKS = [(90.0, -6.0), (107.0, 5.0), (124.0, -5.0)]


def _centre_x(y):
    return 50.0 + 10.0 * np.sin(y / 30.0)


def truth_xy() -> np.ndarray:
    return np.array([[_centre_x(y), y] for y, _ in DOTS])


def frame(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.full(SHAPE, 30, np.float32)
    ys = np.arange(3, 137)
    cv2.polylines(image, [np.column_stack([_centre_x(ys), ys]).astype(np.int32)], False, 200, 20)
    yy, xx = np.mgrid[: SHAPE[0], : SHAPE[1]]
    for y, depth in DOTS:
        image -= depth * np.exp(-((xx - _centre_x(y)) ** 2 + (yy - y) ** 2) / (2 * 1.2**2))
    for y, dx in STREAKS:
        image -= 150 * np.exp(-((xx - _centre_x(y) - dx) ** 2 / (2 * 1.0**2) + (yy - y) ** 2 / (2 * 4.0**2)))
    image = cv2.GaussianBlur(image, (0, 0), 0.7) + rng.normal(0, 3, SHAPE)
    return np.clip(image, 0, 255).astype(np.uint8)


def truth_file(n: int, name: str = "synthetic") -> PointsFile:
    frames = [FramePoints(frame=i, source=f"f{i}", points=truth_xy()) for i in range(n)]
    return PointsFile(kind="truth", scan=name, image_size=(SHAPE[1], SHAPE[0]), pixel_spacing_mm=(0.5, 0.5),
                      frames=frames)


@pytest.fixture(scope="module")
def case() -> TuneCase:
    return TuneCase("synthetic", tuple(frame(i) for i in range(3)), (0.5, 0.5), truth_file(3))


# A deliberately bad start: only the deepest dot passes the blob score (void depth / level: the
# dots score about 0.57, 0.45, 0.36 and 0.30, the streaks 0.55), and the streaks pass the
# inertia limit (they are dropped from about 0.35 on, the dots kept up to 0.6 at least).
BAD = {"blobs.min_score": 0.5, "blobs.min_inertia": 0.2}
PATHS = ("blobs.min_score", "blobs.min_inertia")


def test_search_moves_a_bad_start_into_the_known_good_region(case):
    start = Params.defaults().replace(BAD)
    result = tune([case], start, paths=PATHS, budget=60)
    first, best = result.trace[0].cases[0], result.best_evaluation.cases[0]
    assert first.recall < 0.5  # the bad start misses the shallow dots
    assert best.recall == 1.0 and best.precision == 1.0
    assert best.mean_error_mm < 0.25
    # Known-good region: the score limit below the shallowest dot's, the inertia limit above the
    # streaks'.
    assert result.best.get("blobs.min_score") < 0.3
    assert result.best.get("blobs.min_inertia") > 0.3
    assert result.best_value > result.start_value
    assert result.dims == ("blobs.min_inertia", "blobs.min_score")
    assert result.best.diff(start) and set(result.best.diff(start)) <= set(PATHS)


def test_random_search_also_improves_the_bad_start(case):
    start = Params.defaults().replace(BAD)
    result = tune([case], start, paths=PATHS, method="random", budget=40, rng_seed=3)
    assert result.best_value > result.start_value + 0.2
    assert all(e.changed and set(e.changed) <= set(PATHS) for e in result.trace[1:])


def test_same_inputs_give_the_same_search(case):
    start = Params.defaults().replace(BAD)
    runs = [tune([case], start, paths=PATHS, budget=25, rng_seed=5) for _ in range(2)]
    assert runs[0].best == runs[1].best
    assert [(e.changed, e.value, e.accepted) for e in runs[0].trace] == \
        [(e.changed, e.value, e.accepted) for e in runs[1].trace]


def test_trace_budget_progress_and_several_cases(case):
    other = TuneCase("other", tuple(frame(i) for i in range(10, 12)), (0.5, 0.5), truth_file(2, "other"))
    seen = []
    start = Params.defaults().replace(BAD)
    result = tune([case, other], start, paths=PATHS, budget=7, progress=lambda d, n: seen.append((d, n)),
                  objective=Objective(combine="min"))
    assert result.n_evaluations == 7 and seen == [(i, 7) for i in range(1, 8)]
    assert result.trace[0].params == start and result.trace[0].changed == () and result.trace[0].accepted
    assert [c.name for c in result.trace[0].cases] == ["synthetic", "other"]
    assert len({e.params for e in result.trace}) == 7  # no candidate run twice
    best = result.best_evaluation
    assert best.params == result.best and best.value == result.best_value
    assert best.value == pytest.approx(min(c.value for c in best.cases))
    assert result.best_value == max(e.value for e in result.trace)


def test_unlabelled_truth_frames_are_not_scored(case):
    truth = truth_file(3)
    truth.frames[1] = FramePoints(frame=1, source="f1", points=np.zeros((0, 2)), status="unlabelled")
    partial = TuneCase("partial", case.frames, case.spacing_mm, truth)
    result = tune([partial], Params.defaults(), paths=("blobs.min_score",), budget=1)
    assert result.trace[0].cases[0].n_truth == 2 * len(DOTS)


def test_a_candidate_the_chain_cannot_run_is_recorded_and_left_behind(case, monkeypatch):
    # A stage that refuses a value the schema allows (here: a blob score limit above 0.6).
    real_run = Chain.run

    def run(self, image, **kwargs):
        if kwargs["params"].get("blobs.min_score") > 0.6:
            raise RuntimeError("refused by a stage")
        return real_run(self, image, **kwargs)

    monkeypatch.setattr(Chain, "run", run)
    result = tune([case], Params.defaults().replace({"blobs.min_score": 0.8}), paths=("blobs.min_score",),
                  budget=5)
    assert result.trace[0].error == "synthetic frame 0: RuntimeError: refused by a stage"
    assert result.trace[0].value == -math.inf and result.trace[0].cases == ()
    assert math.isfinite(result.best_value) and result.best.get("blobs.min_score") <= 0.6


def test_cancel_stops_the_search(case):
    runs = []
    with pytest.raises(Cancelled):
        tune([case], Params.defaults().replace(BAD), paths=PATHS, budget=50,
             progress=lambda d, n: runs.append(d), cancel=lambda: len(runs) >= 2)
    assert runs == [1, 2]


def test_objective_values():
    objective = Objective(metric="f1", error_weight_per_mm=0.1, error_allowance_mm=0.5)
    assert objective.case_value(0.8, 0.5, 0.6, 1.5) == pytest.approx(0.5)
    assert objective.case_value(0.8, 0.5, 0.6, 0.2) == pytest.approx(0.6)
    assert Objective(metric="min_recall_precision").case_value(0.8, 0.5, 0.6, math.nan) == pytest.approx(0.5)
    assert Objective(metric="precision").case_value(0.0, math.nan, math.nan, math.nan) == 0.0
    assert Objective(combine="min").combine_values([0.3, 0.7]) == 0.3
    assert Objective().combine_values([0.3, 0.7]) == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs, message", [
    ({"method": "annealing"}, "method"),
    ({"budget": 0}, "budget"),
    ({"stages": ["nonsense"]}, "unknown stage"),
    ({"paths": ["mask.seed"]}, "not a tunable"),
    ({"stages": ["risk"], "paths": ["blobs.min_score"]}, "nothing to tune"),
])
def test_bad_options_are_refused(case, kwargs, message):
    with pytest.raises(ValueError, match=message):
        tune([case], Params.defaults(), **kwargs)


def test_bad_cases_and_objectives_are_refused(case):
    with pytest.raises(ValueError, match="no cases"):
        tune([], Params.defaults())
    with pytest.raises(ValueError, match="names must differ"):
        tune([case, case], Params.defaults(), budget=1)
    detections = truth_file(3)
    detections.kind = "detections"
    with pytest.raises(PointsFileError, match="kind"):
        TuneCase("x", case.frames, case.spacing_mm, detections)
    with pytest.raises(PointsFileError, match="frames"):
        TuneCase("x", case.frames[:2], case.spacing_mm, truth_file(3))
    unlabelled = truth_file(1)
    unlabelled.frames[0].status = "unlabelled"
    with pytest.raises(PointsFileError, match="no labelled frame"):
        TuneCase("x", case.frames[:1], case.spacing_mm, unlabelled)
    scan = Scan.from_arrays(np.stack(case.frames).astype(np.float32), pixel_spacing_mm=(0.6, 0.5))
    with pytest.raises(PointsFileError, match="spacing"):
        TuneCase.from_scan(scan, truth_file(3))
    with pytest.raises(ValueError, match="metric"):
        Objective(metric="accuracy")
    with pytest.raises(ValueError, match="error_weight_per_mm"):
        Objective(error_weight_per_mm=-1.0)


def test_default_dims_are_the_detection_stages():
    paths = [d.path for d in search_dims()]
    assert {p.split(".")[0] for p in paths} == set(DETECTION_STAGES)
    assert "blobs.min_score" in paths and "risk.safe_mm" not in paths and "mask.seed" not in paths


# --- utmr tune -------------------------------------------------------------------------------


@pytest.fixture()
def scan_and_truth(tmp_path):
    folder = tmp_path / "scan"
    folder.mkdir()
    for i in range(2):
        cv2.imwrite(str(folder / f"frame_{i}.png"), frame(i))
    scan = read_scan(folder)
    truth = empty_points_for_scan(scan, "truth")
    for f in truth.frames:
        f.points, f.status = truth_xy(), None
    path = save_points(truth, tmp_path / "truth.json")
    return folder, path


def test_tune_command_writes_the_best_preset_and_trace(scan_and_truth, tmp_path, capsys):
    folder, truth = scan_and_truth
    start = save_preset(Params.defaults().replace(BAD), tmp_path / "start.json")
    out, trace = tmp_path / "best.json", tmp_path / "trace.json"
    assert main(["tune", str(folder), str(truth), "--params", str(start), "--out", str(out), "--trace", str(trace),
                 "--stages", "blobs", "--budget", "40"]) == 0
    printed = capsys.readouterr().out
    assert "start: recall 0.250" in printed and "best:  recall 1.000  precision 1.000" in printed
    best = load_preset(out)
    assert best.get("blobs.min_score") < 0.3 and best.diff(Params.defaults().replace(BAD))
    assert all(p.startswith("blobs.") for p in best.diff(Params.defaults().replace(BAD)))
    runs = json.loads(trace.read_text())["runs"]
    assert len(runs) <= 40 and runs[0]["index"] == 0 and any(r["accepted"] for r in runs[1:])


def test_tune_command_refusals(scan_and_truth, tmp_path, capsys):
    folder, truth = scan_and_truth
    out = tmp_path / "best.json"
    out.write_text("mine")
    assert main(["tune", str(folder), str(truth), "--out", str(out), "--budget", "2"]) == 1
    assert "already exists" in capsys.readouterr().err and out.read_text() == "mine"
    assert main(["tune", str(folder), str(truth), str(folder)]) == 1
    assert "pairs" in capsys.readouterr().err
    assert main(["tune", str(folder), str(truth), "--stages", "blobs,nonsense"]) == 1
    assert "--stages" in capsys.readouterr().err
    assert main(["tune", str(folder), str(truth), "--budget", "0"]) == 1
    assert "--budget" in capsys.readouterr().err
    assert main(["tune", str(folder), str(tmp_path / "missing.json")]) == 1
    assert "missing.json" in capsys.readouterr().err


def test_tuner_scores_the_tracking_chain_as_detect_scan_runs_it():
    import copy

    from utmr.compare.scoring import score_run
    from utmr.phantom import generate_phantom
    from utmr.pipeline import detect_scan, load_preset
    from utmr.pipeline.tuning import Objective, TuneCase, _Runner
    from utmr.points import UNLABELLED
    from utmr.resources import preset_path

    phantom = generate_phantom("low_contrast", seed=1, n_frames=12)
    scan, truth = phantom.to_scan(), copy.deepcopy(phantom.truth_points())
    for k in range(1, truth.n_frames, 2):  # every other frame unlabelled: tracking needs them run anyway
        truth.frames[k].status = UNLABELLED
    params = load_preset(preset_path("phantom"))
    assert params.enabled("tracking")
    _, (case,) = _Runner([TuneCase.from_scan(scan, truth)], Objective(), 10, None, None)._score(params)
    whole = score_run(truth, detect_scan(scan, params), cutoff_mm=5.0).totals
    assert (case.n_correct, case.n_detections) == (whole.n_correct, whole.n_detections)
