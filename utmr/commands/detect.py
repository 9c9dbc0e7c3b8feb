"""``utmr detect SCAN --params PARAMS.json --out DETECTIONS.json [--seed X,Y]``.

Runs the processing chain over every frame of a scan (DICOM folder, multi-frame DICOM file or
PNG folder) and writes a points file of kind ``detections`` (FORMATS.md). Each frame entry
holds the markers as ``points`` and also ``confidence``, ``tip``, ``spline``,
``wall_distance_mm``, ``tip_angle_deg`` and ``seconds``.
"""

from __future__ import annotations

import argparse
import math
import sys

HELP = "run the processing chain over every frame of a scan and write a detections points file"


def parse_seed(text: str) -> tuple[float, float]:
    """``"X,Y"`` (pixels, x = column) -> ``(x, y)``; :class:`UtmrError` naming ``--seed``."""
    from utmr.errors import UtmrError

    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise UtmrError(f"--seed {text!r}: expected X,Y in pixels, e.g. --seed 160,200") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UtmrError(f"--seed {text!r}: coordinates must be finite numbers of pixels")
    if not (x >= 0 and y >= 0):
        raise UtmrError(f"--seed {text!r}: coordinates must be zero or positive")
    return x, y


def check_seed(seed, params, params_path: str, scan) -> None:
    """:class:`UtmrError` when the seed the chain would use (``seed``, from ``--seed``, else
    the preset's ``stages.mask.seed``) lies outside the scan's frames: every fill would fail."""
    from utmr.errors import UtmrError
    from utmr.pipeline.vessel_mask import MaskError, seed_pixel

    where = "--seed"
    if seed is None:
        seed, where = params["mask"]["seed"], f"{params_path}: stages.mask.seed"
    if seed is None or not params.enabled("mask"):
        return
    try:
        seed_pixel(seed, scan.shape)
    except MaskError:
        rows, cols = scan.shape
        raise UtmrError(f"{where} ({seed[0]:g}, {seed[1]:g}) lies outside the {cols} x {rows} frames of "
                        f"{scan.name}; give a seed inside the lumen with --seed X,Y") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scan", metavar="SCAN", help="DICOM folder, multi-frame DICOM file or folder of PNG frames")
    parser.add_argument("--params", required=True, metavar="PARAMS.json", help="preset file (e.g. data/presets/kcl.json)")
    parser.add_argument("--out", required=True, metavar="DETECTIONS.json", help="points file to write (kind detections)")
    parser.add_argument("--seed", metavar="X,Y", help="flood-fill seed inside the lumen, in pixels (default: the "
                        "preset's seed, else automatic)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="STAGE.NAME=VALUE",
                        help="override one parameter of the preset (repeatable), e.g. --set edges.low_threshold=40")
    parser.add_argument("--series", metavar="UID|INDEX", help="series to read when the folder holds several")
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    from utmr.atomic import refuse_existing
    from utmr.pipeline.chain import detect_scan
    from utmr.pipeline.params import apply_overrides, load_preset
    from utmr.points import save_points
    from utmr.scan import read_scan

    refuse_existing(args.out, args.force)
    params = apply_overrides(load_preset(args.params), args.overrides)
    seed = None if args.seed is None else parse_seed(args.seed)
    series = args.series
    if series is not None and series.isdigit():
        series = int(series)
    scan = read_scan(args.scan, series=series)
    check_seed(seed, params, args.params, scan)
    with tqdm(total=scan.n_frames, unit="frame", desc="detect", file=sys.stderr, leave=False) as bar:
        points = detect_scan(scan, params, seed_xy=seed, progress=lambda done, total: bar.update(1))
    path = save_points(points, args.out, force=args.force)
    counts = [len(f.points) for f in points.frames]
    seconds = [f.extra["seconds"] for f in points.frames]
    print(f"{path}: {scan.n_frames} frames, {sum(counts)} markers, {sum(c > 0 for c in counts)} frames with "
          f"markers; chain median {1000 * float(np.median(seconds)):.2f} ms per frame")
    return 0
