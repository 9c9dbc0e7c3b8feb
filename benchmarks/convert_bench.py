"""Conversion speed: ``utmr.convert`` against the thesis tool's way (matplotlib ``savefig`` per frame).

Usage: ``python benchmarks/convert_bench.py [DICOM_DIR] [--repeats N]`` (default: the shared real
series). Prints frames per second for each method (median over repeats) and their ratio. The
matplotlib baseline renders each frame with ``imshow`` on a figure the size of the matrix and
saves it with ``savefig``, as the thesis tool did; only its PNG writing is timed like ours.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

from utmr.convert import convert_scan  # noqa: E402
from utmr.scan import read_scan  # noqa: E402

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "kcl_tse_wire"


def utmr_fps(scan, out: Path) -> float:
    start = time.perf_counter()
    convert_scan(scan, out, bits=8, video=False)
    return scan.n_frames / (time.perf_counter() - start)


def matplotlib_fps(scan, out: Path) -> float:
    out.mkdir()
    start = time.perf_counter()
    for index in range(scan.n_frames):
        figure = Figure(figsize=(6.4, 4.8))
        FigureCanvasAgg(figure)
        axes = figure.add_subplot()
        axes.imshow(scan.frames[index], cmap="gray", vmin=scan.window.low, vmax=scan.window.high)
        axes.set_title(scan.sources[index])
        figure.savefig(out / f"{index:04d}.png")
    return scan.n_frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scan", nargs="?", default=str(DEFAULT))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scan = read_scan(args.scan)
    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            ours.append(utmr_fps(scan, Path(tmp) / f"utmr{repeat}"))
            theirs.append(matplotlib_fps(scan, Path(tmp) / f"mpl{repeat}"))
    a, b = statistics.median(ours), statistics.median(theirs)
    print(f"scan: {args.scan} ({scan.n_frames} frames, {scan.image_size[0]} x {scan.image_size[1]})")
    print(f"utmr convert (8-bit PNG, no video): {a:8.1f} frames/s (median of {args.repeats})")
    print(f"matplotlib imshow + savefig:        {b:8.1f} frames/s (median of {args.repeats})")
    print(f"ratio: {a / b:.1f}x faster")


if __name__ == "__main__":
    main()
