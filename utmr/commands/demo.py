"""``utmr demo --out DIR [--scenario NAME] [--seed N] [--frames N] [--force]``."""

from __future__ import annotations

HELP = "write the built-in synthetic phantom as a DICOM series with its truth.json"


def add_arguments(parser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (must be empty or new)")
    parser.add_argument("--scenario", default="good_contrast", choices=("good_contrast", "low_contrast"),
                        help="acquisition to simulate (default: good_contrast)")
    parser.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same scan (default 0)")
    parser.add_argument("--frames", type=int, metavar="N", help="number of frames (default: the scenario's, 40)")
    parser.add_argument("--force", action="store_true", help="replace a non-empty DIR")


def run(args) -> int:
    from pathlib import Path

    from utmr.atomic import check_folder_target
    from utmr.errors import UtmrError
    from utmr.phantom import generate_phantom, write_phantom
    from utmr.phantom.dicom import TRUTH_NAME

    out = Path(args.out)
    check_folder_target(out, args.force)
    if args.frames is not None and args.frames < 1:
        raise UtmrError(f"--frames {args.frames}: must be at least 1")
    phantom = generate_phantom(args.scenario, seed=args.seed, n_frames=args.frames)
    write_phantom(phantom, out, force=args.force)
    rows, cols = phantom.frames.shape[1:]
    sy, sx = phantom.pixel_spacing_mm
    visible = sum(len(t.markers_xy) for t in phantom.truth)
    hidden = sum(len(t.hidden_xy) for t in phantom.truth)
    last = phantom.sources[-1]
    print(f"wrote {phantom.n_frames} frames ({cols} x {rows} pixels of {sy:g} x {sx:g} mm, "
          f"scenario {phantom.config.scenario}, seed {phantom.config.seed}) to {out}/IM_0001..{last}")
    print(f"wrote {out / TRUTH_NAME}: {visible} visible markers in all frames ({hidden} hidden ones recorded apart), "
          f"seed point {phantom.seed_xy[0]:.1f}, {phantom.seed_xy[1]:.1f}")
    return 0
