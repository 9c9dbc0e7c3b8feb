"""Accuracy and speed of the processing chain with the shipped presets.

Accuracy: the phantom preset (data/presets/phantom.json) on both built-in phantom scenarios,
detections matched one-to-one to the truth within 5 mm (utmr.compare scoring): recall,
precision and mean localisation error, plus how many false detections lie on the phantom's
static air-bubble artefacts (listed in the truth file).

Speed: per-stage and total medians per frame, single-threaded, no cache, every stage switched
on, on 320 x 320 frames: the real series (../shared/data/kcl_tse_wire, kcl preset) and a
320 x 320 phantom (phantom preset). Also the time to draw every display image.

Run: python benchmarks/chain_bench.py [--frames N] [--repeat R] [--cpu]
(``--cpu``: the thread's CPU time instead of wall-clock time, steadier on a shared machine).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from utmr.compare.scoring import score_run
from utmr.phantom import SCENARIOS, generate_phantom
from utmr.pipeline import Chain, apply_overrides, detect_scan, load_preset
from utmr.pipeline.result import IMAGE_NAMES
from utmr.pipeline.schema import STAGE_NAMES
from utmr.resources import PROJECT_ROOT, preset_path

KCL = PROJECT_ROOT.parent / "shared" / "data" / "kcl_tse_wire"
CUTOFF_MM = 5.0
ALL_ON = [f"{name}.enabled=true" for name in STAGE_NAMES] + ["second_pass.filter=true"]


def accuracy(n_frames: int | None) -> None:
    params = load_preset(preset_path("phantom"))
    print(f"accuracy: {preset_path('phantom').name}, one-to-one matching within {CUTOFF_MM:g} mm")
    print(f"{'scenario':<15}{'frames':>7}{'truth':>7}{'found':>7}{'recall':>8}{'precision':>10}"
          f"{'mean err mm':>12}{'FP':>5}{'FP on artefacts':>16}")
    for scenario in SCENARIOS:
        phantom = generate_phantom(scenario, n_frames=n_frames)
        truth = phantom.truth_points()
        detections = detect_scan(phantom.to_scan(), params)
        score = score_run(truth, detections, cutoff_mm=CUTOFF_MM)
        t = score.totals
        artefacts = np.asarray(truth.extra["artefacts"], float).reshape(-1, 2)
        on_artefacts = 0
        spacing = truth.pixel_spacing_mm
        for frame, found in zip(truth.frames, detections.frames):
            if len(found.points) == 0 or len(artefacts) == 0:
                continue
            near_truth = np.zeros(len(found.points), bool)
            if len(frame.points):
                d = np.hypot(*((found.points[:, None, :] - frame.points[None]) * spacing[::-1]).transpose(2, 0, 1))
                near_truth = d.min(axis=1) <= CUTOFF_MM
            da = np.hypot(*((found.points[:, None, :] - artefacts[None]) * spacing[::-1]).transpose(2, 0, 1))
            on_artefacts += int(((da.min(axis=1) <= 3.0) & ~near_truth).sum())
        print(f"{scenario:<15}{t.n_frames:>7}{t.n_truth:>7}{t.n_detections:>7}{t.recall:>8.3f}{t.precision:>10.3f}"
              f"{score.error.mean_mm:>12.3f}{t.n_incorrect:>5}{on_artefacts:>16}")


def timing(label: str, frames: list[np.ndarray], spacing, params, repeat: int, clock=time.perf_counter) -> None:
    chain = Chain(params, cache=False, clock=clock)
    chain.run(frames[0], spacing_mm=spacing)
    per_stage = {name: [] for name in STAGE_NAMES}
    totals, renders, wires = [], [], 0
    for _ in range(repeat):
        result = None
        for index, frame in enumerate(frames):  # in order, each with the last one's track
            result = chain.run(frame, spacing_mm=spacing, frame_index=index,
                               previous=None if result is None else result.track)
            for name, ms in result.timings_ms.items():
                per_stage[name].append(ms)
            totals.append(result.total_ms)
            wires += result.wire is not None
            t0 = clock()
            for name in IMAGE_NAMES:
                result.images[name]
            renders.append((clock() - t0) * 1000.0)
    rows, cols = frames[0].shape
    what = "thread CPU" if clock is time.thread_time else "wall-clock"
    print(f"\nspeed ({what}): {label}; {len(frames)} frames of {cols} x {rows} px x {repeat} runs, 1 thread, "
          f"every stage on; a wire was fitted in {wires} of {len(totals)} runs")
    print(f"{'stage':<14}{'median ms':>10}{'p90 ms':>9}")
    for name in STAGE_NAMES:
        v = np.asarray(per_stage[name])
        print(f"{name:<14}{np.median(v):>10.3f}{np.percentile(v, 90):>9.3f}")
    print(f"{'total':<14}{np.median(totals):>10.3f}{np.percentile(totals, 90):>9.3f}")
    print(f"{'display images':<14}{np.median(renders):>10.3f}{np.percentile(renders, 90):>9.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=None, help="phantom frames for accuracy (default: all)")
    parser.add_argument("--repeat", type=int, default=3, help="timing runs over the frames")
    parser.add_argument("--cpu", action="store_true", help="time the thread's CPU time, not wall-clock time")
    args = parser.parse_args()
    clock = time.thread_time if args.cpu else time.perf_counter
    cv2.setNumThreads(1)
    accuracy(args.frames)
    if Path(KCL).is_dir():
        from utmr.scan import read_scan

        scan = read_scan(KCL)
        params = apply_overrides(load_preset(preset_path("kcl")), ALL_ON)
        timing("real series kcl_tse_wire, kcl preset", [scan.display(i) for i in range(0, scan.n_frames, 2)],
               scan.pixel_spacing_mm, params, args.repeat, clock)
    big = generate_phantom(SCENARIOS["good_contrast"].with_changes(rows=320, cols=320, n_frames=40))
    scan = big.to_scan()
    params = apply_overrides(load_preset(preset_path("phantom")), ALL_ON + [
        'templates.templates=[{"path": "%s", "center": null, "size": 7}]'
        % (PROJECT_ROOT / "data" / "templates" / "phantom_marker_0.png").as_posix()])
    timing("phantom good_contrast at 320 x 320, phantom preset + a template",
           [scan.display(i) for i in range(scan.n_frames)], scan.pixel_spacing_mm, params, args.repeat, clock)


if __name__ == "__main__":
    main()
