"""``utmr gui [PATH] [--preset FILE]`` (and ``utmr`` with no command: the phantom)."""

from __future__ import annotations

HELP = "open the workbench (default: the built-in phantom with its preset)"


def add_arguments(parser) -> None:
    parser.add_argument("path", metavar="PATH", nargs="?",
                        help="scan to open: DICOM folder, multi-frame DICOM file or PNG folder "
                        "(default: the built-in phantom)")
    parser.add_argument("--preset", metavar="FILE", help="parameters to start with (a preset JSON file)")


def run(args) -> int:
    from pathlib import Path

    from utmr.errors import UtmrError

    if args.path is not None and not Path(args.path).exists():
        raise UtmrError(f"{args.path}: no such file or folder")
    if args.preset is not None and not Path(args.preset).is_file():
        raise UtmrError(f"--preset {args.preset}: no such file")
    from utmr.gui.app import run as run_workbench

    return run_workbench(args.path, args.preset)
