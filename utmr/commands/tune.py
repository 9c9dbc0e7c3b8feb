"""``utmr tune SCAN TRUTH.json [SCAN TRUTH.json ...] [--params START.json] [--out BEST.json]
[--stages s1,s2] [--budget N] [--force]``.

Searches the chain's parameters (:mod:`utmr.pipeline.tuning`) that best find the truth's
markers in one or several scans at once, starting from ``--params`` (default: the schema's
defaults), and prints the start's and the best scores per scan and the parameters changed.
With ``--out`` the best parameters are written as a preset; with ``--trace`` every run is
written as JSON (index, changed paths, objective, per-scan scores, accepted).
"""

from __future__ import annotations

import argparse
import sys

HELP = "search the chain's parameters that best find the truth's markers in one or more scans"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("pairs", nargs="+", metavar="SCAN TRUTH.json",
                        help="a scan (DICOM folder, multi-frame file or PNG folder) and its truth points file; "
                        "give several pairs to tune on several scans at once")
    parser.add_argument("--params", metavar="START.json", help="preset to start from (default: the schema's defaults)")
    parser.add_argument("--out", metavar="BEST.json", help="write the best parameters as a preset")
    parser.add_argument("--trace", metavar="TRACE.json", help="write every run of the search as JSON")
    parser.add_argument("--stages", metavar="S1,S2", help="stages whose parameters to search, comma-separated "
                        "(default: every stage the detections depend on, slicing to wire)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="STAGE.NAME=VALUE",
                        help="change one parameter of the start (repeatable)")
    parser.add_argument("--budget", type=int, default=200, metavar="N", help="most candidate runs (default 200)")
    parser.add_argument("--method", choices=("coordinate", "random"), default="coordinate",
                        help="coordinate descent (default) or random search")
    parser.add_argument("--metric", choices=("f1", "min_recall_precision", "recall", "precision"), default="f1",
                        help="rate to maximise per scan (default f1)")
    parser.add_argument("--error-weight", type=float, default=0.1, metavar="W",
                        help="subtract W per mm of mean localisation error (default 0.1)")
    parser.add_argument("--combine", choices=("mean", "min"), default="mean",
                        help="objective over scans: their mean (default) or the worst scan's")
    parser.add_argument("--cutoff-mm", type=float, default=5.0, metavar="D", help="matching cutoff in mm (default 5)")
    parser.add_argument("--rng-seed", type=int, default=0, metavar="N", help="seed of the search's order (default 0)")
    parser.add_argument("--seed", metavar="X,Y", help="flood-fill seed inside the lumen, pixels, for every scan "
                        "(default: the preset's seed, else automatic)")
    parser.add_argument("--force", action="store_true", help="replace existing --out / --trace files")


def _pairs(items: list[str]) -> list[tuple[str, str]]:
    from utmr.errors import UtmrError

    if len(items) % 2:
        raise UtmrError(f"expected SCAN TRUTH.json pairs, got {len(items)} paths ({' '.join(items)}); "
                        "every scan needs its truth file")
    return [(items[i], items[i + 1]) for i in range(0, len(items), 2)]


def _format(case) -> str:
    error = "-" if case.mean_error_mm != case.mean_error_mm else f"{case.mean_error_mm:.3f}"
    return (f"recall {case.recall:.3f}  precision {case.precision:.3f}  F1 {case.f1:.3f}  mean error {error} mm  "
            f"({case.n_correct} of {case.n_truth} truth, {case.n_detections} detections)")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from utmr.atomic import atomic_write_json, refuse_existing
    from utmr.commands.detect import parse_seed
    from utmr.errors import UtmrError
    from utmr.pipeline.params import Params, apply_overrides, load_preset, save_preset
    from utmr.pipeline.tuning import Objective, TuneCase, search_dims, tune
    from utmr.points import load_points
    from utmr.scan import read_scan

    pairs = _pairs(args.pairs)
    for path in (args.out, args.trace):
        if path is not None:
            refuse_existing(path, args.force)
    if args.budget < 1:
        raise UtmrError(f"--budget {args.budget}: must be at least 1")
    stages = None if args.stages is None else [s.strip() for s in args.stages.split(",") if s.strip()]
    try:
        search_dims(stages)
    except ValueError as error:
        raise UtmrError(f"--stages {args.stages}: {error}") from None
    try:
        objective = Objective(metric=args.metric, error_weight_per_mm=args.error_weight, combine=args.combine,
                              cutoff_mm=args.cutoff_mm)
    except ValueError as error:
        raise UtmrError(f"--error-weight {args.error_weight:g} / --cutoff-mm {args.cutoff_mm:g}: {error}") from None
    start = load_preset(args.params) if args.params else Params.defaults()
    start = apply_overrides(start, args.overrides)
    seed = None if args.seed is None else parse_seed(args.seed)
    cases = []
    for scan_path, truth_path in pairs:
        truth = load_points(truth_path)
        if truth.kind != "truth":
            raise UtmrError(f"{truth_path}: kind is {truth.kind!r}; give a truth file (kind 'truth')")
        scan = read_scan(scan_path)
        cases.append(TuneCase.from_scan(scan, truth, name=f"{scan_path} ({scan.name})", seed_xy=seed))
    with tqdm(total=args.budget, unit="run", desc="tune", file=sys.stderr, leave=False) as bar:
        result = tune(cases, start, stages=stages, objective=objective, method=args.method, budget=args.budget,
                      rng_seed=args.rng_seed, progress=lambda done, total: bar.update(done - bar.n))
    first, best = result.trace[0], result.best_evaluation
    if best.error is not None:
        raise UtmrError(f"the chain failed on every candidate ({result.n_evaluations} runs), e.g. {best.error}")
    if first.error is not None:
        print(f"the start failed: {first.error}")
    print(f"tuned {len(result.dims)} coordinates over {len(cases)} scan(s) in {result.n_evaluations} runs: "
          f"objective {result.start_value:.4f} -> {result.best_value:.4f}")
    for index, after in enumerate(best.cases):
        start_line = f"  start: {_format(first.cases[index])}\n" if first.cases else ""
        print(f"{after.name}\n{start_line}  best:  {_format(after)}")
    changed = result.best.diff(start)
    print("changed: " + (", ".join(f"{p} {start.get(p)!r} -> {result.best.get(p)!r}" for p in changed) or "nothing"))
    if args.trace:
        atomic_write_json(args.trace, {
            "objective": {"metric": objective.metric, "error_weight_per_mm": objective.error_weight_per_mm,
                          "combine": objective.combine, "cutoff_mm": objective.cutoff_mm},
            "dims": list(result.dims),
            "runs": [{"index": e.index, "changed": list(e.changed), "value": _num(e.value), "accepted": e.accepted,
                      "error": e.error,
                      "cases": [{"name": c.name, "recall": _num(c.recall), "precision": _num(c.precision),
                                 "f1": _num(c.f1), "mean_error_mm": _num(c.mean_error_mm)} for c in e.cases]}
                     for e in result.trace],
        })
        print(f"wrote {args.trace}")
    if args.out:
        path = save_preset(result.best, args.out, force=args.force, name="tuned",
                           description=f"utmr tune on {', '.join(s for s, _ in pairs)} ({objective.metric}, "
                           f"{result.n_evaluations} runs)")
        print(f"wrote {path}")
    return 0


def _num(value: float) -> float | None:
    """``value``, or None where JSON has no number (NaN, infinite)."""
    return float(value) if value == value and abs(value) != float("inf") else None
