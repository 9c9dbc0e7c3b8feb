"""``utmr header PATH [--json]``."""

from __future__ import annotations

import json

HELP = "print the scan parameters of a DICOM folder, multi-frame file or PNG folder"


def add_arguments(parser) -> None:
    parser.add_argument("path", metavar="PATH", help="DICOM folder, multi-frame DICOM file or PNG folder")
    parser.add_argument("--json", action="store_true", help="print JSON for scripts instead of a table")
    parser.add_argument("--series", help="which series of a folder holding several (index, #number, UID or description)")


def run(args) -> int:
    from utmr.header import format_table, header_document, header_rows
    from utmr.scan import read_scan

    scan = read_scan(args.path, series=args.series)
    if args.json:
        print(json.dumps(header_document(scan), indent=2))
    else:
        print(format_table(header_rows(scan)))
    return 0
