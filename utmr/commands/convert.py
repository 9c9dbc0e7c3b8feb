"""``utmr convert DICOM_DIR OUT_DIR [--fps N] [--no-video] [--bits 8|16] [--force]``."""

from __future__ import annotations

import sys

HELP = "convert a scan to lossless PNG frames, an MP4 and a manifest"


def parse_window(text: str):
    from utmr.errors import UtmrError
    from utmr.scan import Window

    try:
        center, width = (float(v) for v in text.split(","))
    except ValueError:
        raise UtmrError(f"--window {text!r}: expected CENTER,WIDTH, e.g. 1000,1800") from None
    if width <= 0:
        raise UtmrError(f"--window {text!r}: width must be positive")
    return Window(center, width)


def add_arguments(parser) -> None:
    parser.add_argument("source", metavar="DICOM_DIR", help="DICOM folder or multi-frame DICOM file")
    parser.add_argument("out_dir", metavar="OUT_DIR", help="output folder (must be empty or new)")
    parser.add_argument("--fps", type=float, help="video frame rate (default: the scan's own)")
    parser.add_argument("--no-video", action="store_true", help="write PNGs and the manifest only")
    parser.add_argument("--bits", type=int, choices=(8, 16), default=8,
                        help="8: series window (default); 16: stored values, exact")
    parser.add_argument("--window", help="override the series window: CENTER,WIDTH in rescaled units")
    parser.add_argument("--series", help="which series of a folder holding several")
    parser.add_argument("--force", action="store_true", help="replace a non-empty OUT_DIR")


def run(args) -> int:
    from pathlib import Path

    from tqdm import tqdm

    from utmr.atomic import check_folder_target
    from utmr.convert import convert_scan
    from utmr.scan import read_scan

    out = Path(args.out_dir)
    check_folder_target(out, args.force)
    window = parse_window(args.window) if args.window else None
    with tqdm(desc="reading", unit="file", file=sys.stderr, leave=False, disable=None) as bar:
        def reading(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()

        scan = read_scan(args.source, series=args.series, progress=reading, skip_bad_frames=True)
    with tqdm(desc="converting", total=scan.n_frames, unit="frame", file=sys.stderr, disable=None) as bar:
        def converting(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()

        report = convert_scan(scan, out, bits=args.bits, fps=args.fps, video=not args.no_video,
                              window=window, force=args.force, progress=converting)
    print(f"wrote {report.n_frames} PNG frames ({args.bits}-bit)"
          + (f", {report.video}" if report.video else "") + f" and manifest.json to {report.out_dir}")
    for name, why in report.skipped:
        print(f"skipped {name}: {why}", file=sys.stderr)
    for name, why in report.lost:
        print(f"LOST {name}: {why}", file=sys.stderr)
    if report.lost:
        print(f"utmr convert: {len(report.lost)} frame(s) could not be converted", file=sys.stderr)
        return 1
    return 0
