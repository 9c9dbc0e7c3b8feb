"""``utmr label SCAN [POINTS.json]``: the ground-truth labeller on its own."""

from __future__ import annotations

HELP = "label marker positions on a scan (ground truth) or export labels as 3D Slicer markups"


def add_arguments(parser) -> None:
    parser.add_argument("scan", metavar="SCAN", help="DICOM folder, multi-frame DICOM file or PNG folder")
    parser.add_argument(
        "points",
        metavar="POINTS.json",
        nargs="?",
        help="truth points file to continue (opened at the frame where labelling stopped), or to "
        "start if it does not exist; without it, labels are unsaved until Save As",
    )
    parser.add_argument("--series", help="which series of a folder holding several (index, #number, UID or description)")
    parser.add_argument("--no-autosave", action="store_true", help="save only on request (asks before closing)")
    parser.add_argument("--preset", metavar="PRESET.json", help="processing-chain preset for pre-labelling (default: phantom)")
    parser.add_argument(
        "--export-slicer",
        metavar="OUT.mrk.json",
        help="do not open the window: write the labelled points of POINTS.json as 3D Slicer markups "
        "(LPS mm from the DICOM geometry) and exit",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --export-slicer file")


def run(args) -> int:
    from utmr.errors import UtmrError
    from utmr.scan import read_scan

    scan = read_scan(args.scan, series=args.series)
    if args.export_slicer:
        from utmr.labeler.slicer_export import export_markups
        from utmr.points import load_points

        if not args.points:
            raise UtmrError("--export-slicer needs the POINTS.json file to export")
        written = export_markups(load_points(args.points), scan, args.export_slicer, force=args.force)
        print(f"wrote {written}")
        return 0

    import sys

    from PyQt5.QtWidgets import QApplication

    from utmr.labeler.widget import run_standalone

    app = QApplication.instance() or QApplication(sys.argv[:1])
    window = run_standalone(scan, args.points, autosave=not args.no_autosave)
    if args.preset:
        from utmr.pipeline.params import load_preset

        window.labeler.set_params(load_preset(args.preset), args.preset)
    window.show()
    return int(app.exec_())
