"""The built-in phantom beside the real series: a picture to judge by eye, and generation time.

Usage: ``python benchmarks/phantom_vs_real.py [REAL_DIR] [--frame N] [--seed N] [--repeats N]
[--out PNG]`` (defaults: the shared real series ``kcl_tse_wire``, real frame 2, seed 0, 5 repeats,
``bench-output/phantom_vs_real.png``).

The top row shows whole frames at the same millimetre scale, each through its series window:
the real frame, then a frame of each phantom scenario. The middle row zooms into 60 x 80 mm
around the marker voids (the real ones are in the lower aorta of the early frames). The bottom
row repeats the phantom zooms with their truth: green visible markers, red hidden ones, blue
static artefacts that are not markers. Prints the median generation time of each scenario
(wall clock and CPU time of this process, which differ when other work shares the machine).
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

from utmr.atomic import atomic_write_bytes  # noqa: E402
from utmr.phantom import SCENARIOS, generate_phantom  # noqa: E402
from utmr.scan import read_scan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_REAL = ROOT.parent / "shared" / "data" / "kcl_tse_wire"
DEFAULT_OUT = ROOT / "bench-output" / "phantom_vs_real.png"
REAL_VOID_CENTRE_MM = (160.0, 190.0)  # (x, y) lower aorta of the shared series' early frames
ZOOM_MM = (60.0, 80.0)  # (width, height)


def extent(shape, spacing):
    """``imshow`` extent in mm so that pixel centres sit at ``index * spacing``."""
    rows, cols = shape
    sy, sx = spacing
    return (-0.5 * sx, (cols - 0.5) * sx, (rows - 0.5) * sy, -0.5 * sy)


def show(axes, image_u8, spacing, title, centre_mm=None):
    axes.imshow(image_u8, cmap="gray", vmin=0, vmax=255, extent=extent(image_u8.shape, spacing),
                interpolation="nearest")
    axes.set_title(title, fontsize=9)
    if centre_mm is not None:
        cx, cy = centre_mm
        axes.set_xlim(cx - ZOOM_MM[0] / 2, cx + ZOOM_MM[0] / 2)
        axes.set_ylim(cy + ZOOM_MM[1] / 2, cy - ZOOM_MM[1] / 2)
    axes.tick_params(labelsize=7)
    axes.set_xlabel("mm", fontsize=7)


def overlay(axes, phantom, index):
    sy, sx = phantom.pixel_spacing_mm
    truth = phantom.truth[index]
    for points, colour in ((truth.markers_xy, "lime"), (truth.hidden_xy, "red"), (phantom.artefacts_xy, "cyan")):
        if len(points):
            axes.scatter(points[:, 0] * sx, points[:, 1] * sy, s=60, facecolors="none", edgecolors=colour,
                         linewidths=0.8)
    axes.plot(truth.tip_xy[0] * sx, truth.tip_xy[1] * sy, "+", color="yellow", markersize=8)


def void_centre_mm(phantom, index):
    """Middle of the visible markers in the upper half of the view (the aorta)."""
    sy, sx = phantom.pixel_spacing_mm
    xy = phantom.truth[index].markers_xy
    upper = xy[xy[:, 1] < phantom.frames.shape[1] * 0.6] if len(xy) else xy
    chosen = upper if len(upper) else np.array([phantom.truth[index].tip_xy])
    return float(np.median(chosen[:, 0]) * sx), float(np.median(chosen[:, 1]) * sy + 10.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("real", nargs="?", default=str(DEFAULT_REAL))
    parser.add_argument("--frame", type=int, default=2, help="real frame index (default 2)")
    parser.add_argument("--phantom-frame", type=int, default=0, help="phantom frame index (default 0)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=str(DEFAULT_OUT))
    args = parser.parse_args()

    timings, cpu_timings = {}, {}
    phantoms = {}
    for name in SCENARIOS:
        seconds, cpu = [], []
        for repeat in range(args.repeats):
            start, start_cpu = time.perf_counter(), time.process_time()
            generate_phantom(name, seed=args.seed + repeat)
            seconds.append(time.perf_counter() - start)
            cpu.append(time.process_time() - start_cpu)
        timings[name], cpu_timings[name] = seconds, cpu
        phantoms[name] = generate_phantom(name, seed=args.seed)

    real = read_scan(args.real)
    figure = Figure(figsize=(12, 14), dpi=110)
    FigureCanvasAgg(figure)
    grid = figure.subplots(3, 3)
    real_title = f"real: {real.name} frame {args.frame}\n{real.header.get('sequence')} " \
                 f"{real.header.get('slice_thickness_mm'):g} mm slice, {real.pixel_spacing_mm[0]:g} mm px"
    show(grid[0, 0], real.display(args.frame), real.pixel_spacing_mm, real_title)
    show(grid[1, 0], real.display(args.frame), real.pixel_spacing_mm, "real: lower aorta", REAL_VOID_CENTRE_MM)
    grid[2, 0].axis("off")
    grid[2, 0].text(0.0, 0.5, "\n".join(
        [f"{name}: {statistics.median(s):.2f} s median ({len(s)} runs)" for name, s in timings.items()]
        + ["", "green: visible truth markers", "red: hidden (out of plane / outside)",
           "cyan: static artefacts (not markers)", "yellow +: wire tip"]), fontsize=9, va="center")
    for column, (name, phantom) in enumerate(phantoms.items(), start=1):
        scan = phantom.to_scan()
        c = phantom.config
        image = scan.display(args.phantom_frame)
        title = f"phantom {name} frame {args.phantom_frame}\n{scan.header['sequence']} " \
                f"{c.slice_thickness_mm:g} mm slice, {c.pixel_spacing_mm[0]:g} mm px"
        show(grid[0, column], image, phantom.pixel_spacing_mm, title)
        centre = void_centre_mm(phantom, args.phantom_frame)
        show(grid[1, column], image, phantom.pixel_spacing_mm, f"phantom {name}: markers", centre)
        show(grid[2, column], image, phantom.pixel_spacing_mm, f"phantom {name}: truth", centre)
        overlay(grid[2, column], phantom, args.phantom_frame)
    for axes in grid[0]:
        axes.set_xlim(-5, 305)
        axes.set_ylim(305, -5)
    figure.tight_layout()
    out = Path(args.out)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    atomic_write_bytes(out, buffer.getvalue())
    for name, seconds in timings.items():
        frames = phantoms[name].n_frames
        print(f"{name}: {statistics.median(seconds):.3f} s wall, {statistics.median(cpu_timings[name]):.3f} s CPU "
              f"median over {len(seconds)} runs ({frames} frames, "
              f"{phantoms[name].frames.shape[2]} x {phantoms[name].frames.shape[1]})")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
