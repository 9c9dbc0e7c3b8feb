"""Median time of the detection and geometry stages 7-12 on a synthetic 320 x 320 frame.

The frame: a bright curved vessel (radius 10 px) on a dark, noisy background, with ten dark
marker voids along its centre line (a large tip void and nine small ones), the vessel mask
known exactly, two templates cut from the frame (11 x 11 at the tip, 7 x 7 at a small void),
~100 spline samples. Single-threaded (``cv2.setNumThreads(1)``). Prints one line per stage:
the median wall-clock time and the median CPU time of the thread in ms over ``--repeat`` runs
after a warm-up (on a shared machine the CPU time is the steadier of the two), and the sums
of the medians of the stages the chain runs per frame (the exact EDT and the overlay are reported but
not counted: the first is a reference, the second is drawn only for display).

``--tune-malloc`` first sets glibc's mmap and trim thresholds (``mallopt``) so that freed
arrays of a few hundred kB stay in the heap instead of being returned to the kernel and
page-faulted in again on the next frame; on small VMs that page faulting alone can cost more
than the arithmetic. Compare the two runs to see how much of the time it is.

Usage: ``python benchmarks/stages_bench.py [--repeat N] [--tune-malloc]``
"""

from __future__ import annotations

import argparse
import ctypes
import time

import cv2
import numpy as np

from utmr.pipeline.grouping import group_candidates
from utmr.pipeline.markers import Candidates, cut_template, detect_blobs, mask_bbox, match_templates
from utmr.pipeline.risk import draw_overlay, risk_colors
from utmr.pipeline.tip_angle import tip_angle
from utmr.pipeline.walls import exact_wall_distance, sparse_ray_distance
from utmr.pipeline.wire import fit_wire

SPACING = (0.9375, 0.9375)
BLOBS = dict(min_threshold=40, max_threshold=200, threshold_step=20, min_area=3, max_area=80,
             min_circularity=0.5, min_convexity=0.7, min_inertia=0.3)


def synthetic_frame(seed: int = 0):
    """(image uint8, mask bool, marker centres (10, 2) from the tip) of a 320 x 320 frame."""
    h = w = 320
    t = np.linspace(0.0, 1.0, 400)
    centre = np.column_stack([160 + 50 * np.sin(2.2 * t + 0.3), 20 + 280 * t])
    mask = np.zeros((h, w), np.uint8)
    cv2.polylines(mask, [np.round(centre * 16).astype(np.int32)], False, 1, 21, cv2.LINE_8, 4)
    mask = mask.astype(bool)
    ss = 4
    yy, xx = np.mgrid[0 : h * ss, 0 : w * ss]
    hx, hy = (xx + 0.5) / ss - 0.5, (yy + 0.5) / ss - 0.5
    fine = np.where(np.repeat(np.repeat(mask, ss, 0), ss, 1), 210.0, 25.0)
    idx = np.linspace(60, 330, 10).astype(int)
    markers = centre[idx][::-1]
    for k, (cx, cy) in enumerate(markers):
        r = 2.8 if k == 0 else 1.8
        near = (np.abs(hx - cx) < 5) & (np.abs(hy - cy) < 5)
        fine[near & ((hx - cx) ** 2 + (hy - cy) ** 2 <= r * r)] = 60.0
    img = fine.reshape(h, ss, w, ss).mean(axis=(1, 3))
    img += np.random.default_rng(seed).normal(0.0, 6.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), mask, markers


def median_ms(fn, repeat: int) -> tuple[float, float]:
    """(median wall-clock ms, median thread CPU ms) of ``fn`` over ``repeat`` runs."""
    for _ in range(10):
        fn()
    wall = np.empty(repeat)
    cpu = np.empty(repeat)
    for i in range(repeat):
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        fn()
        wall[i], cpu[i] = time.perf_counter_ns() - t0, time.thread_time_ns() - c0
    return float(np.median(wall) / 1e6), float(np.median(cpu) / 1e6)


def tune_malloc() -> None:
    libc = ctypes.CDLL("libc.so.6")
    m_trim_threshold, m_mmap_threshold = -1, -3
    libc.mallopt(m_mmap_threshold, 64 << 20)
    libc.mallopt(m_trim_threshold, 256 << 20)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=300, help="timed runs per stage (default 300)")
    parser.add_argument("--tune-malloc", action="store_true", help="set glibc mmap/trim thresholds first")
    args = parser.parse_args()
    if args.tune_malloc:
        tune_malloc()
    cv2.setNumThreads(1)

    image, mask, truth = synthetic_frame()
    templates = [cut_template(image, truth[0], 11), cut_template(image, truth[5], 7)]
    roi = mask_bbox(mask, margin_px=4)
    tm = match_templates(image, templates, threshold=0.7, roi=roi)
    blobs = detect_blobs(image, **BLOBS, roi=roi, mask=mask)
    cands = Candidates.concat(tm, blobs)
    markers = group_candidates(cands, distance_px=3.0)
    wire = fit_wire(markers.xy, mask=mask, marker_score=markers.score, marker_size=markers.size_px)
    walls = sparse_ray_distance(mask, wire.spline_xy, spacing_mm=SPACING)
    colours = risk_colors(walls.distance_mm, safe_mm=5.0, medium_mm=3.0, danger_mm=1.5)
    angle = tip_angle(mask, wire.spline_xy, wire.tip_xy, box_width_px=24, box_height_px=24)
    err = np.hypot(*(wire.markers_xy - truth).T) if len(wire.markers_xy) == len(truth) else None

    stages = [
        ("7 templates (2)", lambda: match_templates(image, templates, threshold=0.7, roi=roi), True),
        ("7 blobs", lambda: detect_blobs(image, **BLOBS, roi=roi, mask=mask), True),
        ("8 grouping", lambda: group_candidates(cands, distance_px=3.0), True),
        ("9 wire", lambda: fit_wire(markers.xy, mask=mask, marker_score=markers.score,
                                    marker_size=markers.size_px), True),
        ("10 walls sparse", lambda: sparse_ray_distance(mask, wire.spline_xy, spacing_mm=SPACING), True),
        ("11 tip angle", lambda: tip_angle(mask, wire.spline_xy, wire.tip_xy, box_width_px=24,
                                           box_height_px=24), True),
        ("12 risk colours", lambda: risk_colors(walls.distance_mm, safe_mm=5.0, medium_mm=3.0,
                                                danger_mm=1.5), True),
        ("10 walls exact (reference)", lambda: exact_wall_distance(mask, wire.spline_xy, spacing_mm=SPACING), False),
        ("12 overlay (display)", lambda: draw_overlay(
            image, spline_xy=wire.spline_xy, segment_rgb=colours, markers_xy=wire.markers_xy,
            tip_xy=wire.tip_xy, tip_box=angle.box, min_point=wire.spline_xy[walls.min_index()],
            min_label="1.0 mm", angle_label="10 deg"), False),
    ]
    print(f"frame 320 x 320, {len(cands)} candidates ({len(tm)} template, {len(blobs)} blob), "
          f"{len(markers)} markers, {len(wire.spline_xy)} spline samples, roi {roi}, "
          f"malloc {'tuned' if args.tune_malloc else 'default'}")
    if err is not None:
        print(f"marker error vs truth: mean {err.mean():.3f} px, max {err.max():.3f} px; tip angle "
              f"{angle.angle_deg:.1f} deg; min wall distance {walls.distance_mm.min():.2f} mm")
    total_wall = total_cpu = 0.0
    print(f"{'stage':28s} {'wall ms':>9s} {'cpu ms':>8s}")
    for name, fn, counted in stages:
        wall, cpu = median_ms(fn, args.repeat)
        if counted:
            total_wall += wall
            total_cpu += cpu
        print(f"{name:28s} {wall:9.3f} {cpu:8.3f}")
    print(f"{'sum of stages 7-12':28s} {total_wall:9.3f} {total_cpu:8.3f}")


if __name__ == "__main__":
    main()
