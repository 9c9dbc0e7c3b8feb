"""``utmr compare TRUTH DETECTIONS [DETECTIONS ...] [--cutoff-mm D] [--method M] [--out DIR]``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

HELP = "match detections to truth frame by frame, print the summary and write a report folder"


def _cutoff(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of mm, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number of mm, got {text!r}")
    return value


def add_arguments(parser) -> None:
    parser.add_argument("truth", metavar="TRUTH", help="points file of kind truth")
    parser.add_argument(
        "detections", metavar="DETECTIONS", nargs="+",
        help="points file(s) of detections; several compare runs (the first is the t-test reference)",
    )
    parser.add_argument(
        "--cutoff-mm", type=_cutoff, default=5.0, metavar="D",
        help="longest distance in mm at which a detection still matches a truth point (default 5)",
    )
    parser.add_argument(
        "--method", choices=("optimal", "greedy"), default="optimal",
        help="optimal assignment (default) or the thesis's greedy nearest-pair matching",
    )
    parser.add_argument("--out", metavar="DIR", help="write per_frame.csv, summary.json, table.md and plots here")
    parser.add_argument("--force", action="store_true", help="replace a non-empty --out folder")
    parser.add_argument(
        "--label", action="append", metavar="NAME",
        help="name of a run in tables (once per DETECTIONS file; default: the file name)",
    )


def _labels(paths: list[str], given: list[str] | None) -> list[str]:
    from utmr.errors import UtmrError

    if given is not None:
        if len(given) != len(paths):
            raise UtmrError(f"--label: given {len(given)} times for {len(paths)} DETECTIONS files")
        return list(given)
    stems = [Path(p).stem for p in paths]
    return stems if len(set(stems)) == len(stems) else [str(p) for p in paths]


def run(args) -> int:
    from utmr.atomic import check_not_holding
    from utmr.compare import score_run
    from utmr.compare.report import format_summary, run_t_tests, write_report
    from utmr.points import load_points

    if args.out:
        check_not_holding(args.out, [args.truth, *args.detections])
    truth = load_points(args.truth)
    labels = _labels(args.detections, args.label)
    scores = []
    for path, label in zip(args.detections, labels):
        detections = load_points(path)
        if detections.scan != truth.scan:
            print(
                f"utmr compare: warning: {path} is for scan {detections.scan!r}, "
                f"{args.truth} for {truth.scan!r}",
                file=sys.stderr,
            )
        scores.append(
            score_run(
                truth,
                detections,
                cutoff_mm=args.cutoff_mm,
                method=args.method,
                label=label,
                truth_name=str(args.truth),
                detections_name=str(path),
            )
        )
    if args.out:
        write_report(scores, args.out, force=args.force)
    for score in scores:
        print(format_summary(score))
    for score, test in zip(scores, run_t_tests(scores)):
        if test is not None:
            print(f"Welch t-test {score.label} vs {scores[0].label}: {test.sentence}")
    if args.out:
        print(f"report written to {args.out}")
    return 0
