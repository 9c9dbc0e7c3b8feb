"""The comparison report: terminal summary, per-frame CSV, summary JSON, Markdown table, plots.

A report folder for one run holds ``per_frame.csv``, ``summary.json``, ``table.md`` and the
plots ``per_frame.png``, ``error_histogram.png``, ``error_scatter.png``. For several runs,
``summary.json``, ``table.md`` and ``runs_error.png`` sit at the top and each run's CSV and
plots in a sub-folder named after its label. The folder is built atomically: on failure
nothing is left behind. Errors and offsets are in mm; ``summary.json`` writes undefined values
(NaN) as ``null``.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

from utmr.atomic import atomic_directory, atomic_write_bytes, atomic_write_json, atomic_write_text
from utmr.compare.scoring import RunScore
from utmr.compare.statistics import TestResult, welch_t_test

SUMMARY_FORMAT = "utmr.compare.summary"
SUMMARY_VERSION = 1
PER_FRAME_COLUMNS = (
    "frame",
    "source",
    "truth",
    "detections",
    "correct",
    "missed",
    "incorrect",
    "recall",
    "precision",
    "mean_error_mm",
)


def _finite(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def run_t_tests(scores: Sequence[RunScore], *, reference: int = 0) -> tuple[TestResult | None, ...]:
    """Welch t-test of each run's errors against the ``reference`` run's (``None`` for the
    reference itself)."""
    ref = scores[reference]
    return tuple(
        None
        if i == reference
        else welch_t_test(ref.pairs.error_mm, s.pairs.error_mm, names=(ref.label, s.label))
        for i, s in enumerate(scores)
    )


def _test_dict(result: TestResult) -> dict:
    return {
        "test": result.name,
        "statistic": _finite(result.statistic),
        "p_value": _finite(result.p_value),
        "n": list(result.n),
        "skipped": result.skipped,
        "sentence": result.sentence,
    }


def run_dict(score: RunScore) -> dict:
    """One run's figures as a JSON-ready dict (NaN as ``None``)."""
    t, e = score.totals, score.error
    return {
        "label": score.label,
        "truth": score.truth_name,
        "detections": score.detections_name,
        "method": score.method,
        "cutoff_mm": score.cutoff_mm,
        "pixel_spacing_mm": list(score.pixel_spacing_mm),
        "frames_scored": t.n_frames,
        "frames_skipped_unlabelled": t.n_skipped,
        "skipped_frames": list(score.skipped_frames),
        "truth_points": t.n_truth,
        "detections_points": t.n_detections,
        "correct": t.n_correct,
        "missed": t.n_missed,
        "incorrect": t.n_incorrect,
        "recall": _finite(t.recall),
        "precision": _finite(t.precision),
        "f1": _finite(t.f1),
        "incorrect_per_frame": _finite(t.incorrect_per_frame),
        "frames_without_detection": list(t.frames_without_detection),
        "error_mm": {
            "n": e.n,
            "mean": _finite(e.mean_mm),
            "sd": _finite(e.sd_mm),
            "rms": _finite(e.rms_mm),
            "median": _finite(e.median_mm),
            "p95": _finite(e.p95_mm),
            "max": _finite(e.max_mm),
            "bias_dx": _finite(e.bias_dx_mm),
            "bias_dy": _finite(e.bias_dy_mm),
            "bias": _finite(e.bias_mm),
        },
        "shapiro_wilk": _test_dict(score.normality),
    }


def summary_dict(scores: Sequence[RunScore], *, reference: int = 0) -> dict:
    """The ``summary.json`` document: every run, and t-tests of each run against the reference."""
    tests = run_t_tests(scores, reference=reference)
    return {
        "format": SUMMARY_FORMAT,
        "version": SUMMARY_VERSION,
        "runs": [run_dict(s) for s in scores],
        "t_tests": [
            {"run": s.label, "reference": scores[reference].label, **_test_dict(r)}
            for s, r in zip(scores, tests)
            if r is not None
        ],
    }


def per_frame_csv(score: RunScore) -> str:
    """The per-frame table as CSV text (columns :data:`PER_FRAME_COLUMNS`; blank = undefined)."""
    table = score.per_frame
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(PER_FRAME_COLUMNS)

    def number(value: float) -> str:
        return "" if not math.isfinite(value) else f"{value:.6g}"

    for i in range(table.frame.size):
        writer.writerow(
            [
                int(table.frame[i]),
                table.source[i],
                int(table.n_truth[i]),
                int(table.n_detections[i]),
                int(table.n_correct[i]),
                int(table.n_missed[i]),
                int(table.n_incorrect[i]),
                number(table.recall[i]),
                number(table.precision[i]),
                number(table.mean_error_mm[i]),
            ]
        )
    return buffer.getvalue()


def _mm(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{value:.2f}"


def _percent(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{100.0 * value:.1f}"


def _p_cell(result: TestResult | None, reference_label: str) -> str:
    if result is None:
        return "reference"
    if not result.ran:
        return f"not run ({result.skipped})"
    return f"p = {result.p_value:.3g} vs {reference_label}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def wrong_fraction(score: RunScore) -> float:
    """Incorrect detections / all detections (NaN without detections)."""
    t = score.totals
    return t.n_incorrect / t.n_detections if t.n_detections else math.nan


def runs_table_markdown(scores: Sequence[RunScore], *, reference: int = 0) -> str:
    """Markdown table over runs in the shape of the thesis's Table 6.1 (run, SD, mean, RMS,
    Shapiro–Wilk, t-test, correct %, wrong %), then the bias table and the p-values in words."""
    tests = run_t_tests(scores, reference=reference)
    ref_label = scores[reference].label
    first = scores[0]
    truths = sorted({s.truth_name for s in scores})
    lines = [
        f"# Comparison against {', '.join(truths)}",
        "",
        f"Matching: {first.method}, cutoff {first.cutoff_mm:g} mm. "
        + "; ".join(
            f"{s.label}: {s.totals.n_frames} frames scored, {s.totals.n_skipped} unlabelled skipped"
            for s in scores
        )
        + ".",
        "",
        "| run | SD (mm) | mean (mm) | RMS (mm) | Shapiro–Wilk | t-test | correct % | wrong % |",
        "| --- | ---: | ---: | ---: | --- | --- | ---: | ---: |",
    ]
    for score, test in zip(scores, tests):
        e = score.error
        sw = score.normality
        sw_cell = f"W = {sw.statistic:.3f}, p = {sw.p_value:.3g}" if sw.ran else f"not run ({sw.skipped})"
        lines.append(
            "| "
            + " | ".join(
                _cell(c)
                for c in (
                    score.label,
                    _mm(e.sd_mm),
                    _mm(e.mean_mm),
                    _mm(e.rms_mm),
                    sw_cell,
                    _p_cell(test, ref_label),
                    _percent(score.totals.recall),
                    _percent(wrong_fraction(score)),
                )
            )
            + " |"
        )
    lines += [
        "",
        "Errors are distances in mm between matched truth and detected points. "
        "correct % = correct / truth points (detection rate); "
        "wrong % = incorrect / all detections.",
        "",
        "## Bias and spread",
        "",
        "| run | bias dx (mm) | bias dy (mm) | bias (mm) | median (mm) | 95th pct (mm) | "
        "F1 % | incorrect / frame | frames without detection |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for score in scores:
        e, t = score.error, score.totals
        lines.append(
            "| "
            + " | ".join(
                _cell(c)
                for c in (
                    score.label,
                    _mm(e.bias_dx_mm),
                    _mm(e.bias_dy_mm),
                    _mm(e.bias_mm),
                    _mm(e.median_mm),
                    _mm(e.p95_mm),
                    _percent(t.f1),
                    "—" if not math.isfinite(t.incorrect_per_frame) else f"{t.incorrect_per_frame:.2f}",
                    str(len(t.frames_without_detection)),
                )
            )
            + " |"
        )
    lines += [
        "",
        "Bias is the mean offset detection − truth: dx along x (columns, + = right), "
        "dy along y (rows, + = down).",
        "",
        "## What the p-values mean",
        "",
    ]
    for score, test in zip(scores, tests):
        lines.append(f"- {score.label}, Shapiro–Wilk (are the errors normally distributed?): "
                     f"{score.normality.sentence}")
        if test is not None:
            lines.append(f"- {score.label} vs {ref_label}, Welch t-test (do the mean errors differ?): "
                         f"{test.sentence}")
    return "\n".join(lines) + "\n"


def format_summary(score: RunScore) -> str:
    """A few lines for the terminal: counts, rates, error figures, bias and normality."""
    t, e = score.totals, score.error
    no_detection = ", ".join(str(i) for i in t.frames_without_detection[:10])
    if len(t.frames_without_detection) > 10:
        no_detection += ", ..."
    lines = [
        f"{score.label}: {score.detections_name} vs {score.truth_name} "
        f"({score.method} matching, cutoff {score.cutoff_mm:g} mm)",
        f"  frames scored {t.n_frames}, skipped {t.n_skipped} unlabelled",
        f"  truth {t.n_truth}  detections {t.n_detections}  correct {t.n_correct}  "
        f"missed {t.n_missed}  incorrect {t.n_incorrect}",
        f"  recall {_percent(t.recall)}%  precision {_percent(t.precision)}%  F1 {_percent(t.f1)}%  "
        f"incorrect/frame {'—' if not math.isfinite(t.incorrect_per_frame) else f'{t.incorrect_per_frame:.2f}'}  "
        f"frames without detection {len(t.frames_without_detection)}"
        + (f" ({no_detection})" if no_detection else ""),
        f"  error (mm) over {e.n} pairs: mean {_mm(e.mean_mm)}  SD {_mm(e.sd_mm)}  RMS {_mm(e.rms_mm)}  "
        f"median {_mm(e.median_mm)}  95th pct {_mm(e.p95_mm)}",
        f"  bias (mm): dx {_mm(e.bias_dx_mm)}  dy {_mm(e.bias_dy_mm)}  |bias| {_mm(e.bias_mm)}  "
        f"(detection − truth; + = right, down)",
        f"  Shapiro–Wilk: {score.normality.sentence}",
    ]
    return "\n".join(lines)


def _folder_names(labels: Sequence[str]) -> list[str]:
    names: list[str] = []
    for label in labels:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", label).strip("._") or "run"
        name, k = base, 2
        while name in names:
            name, k = f"{base}_{k}", k + 1
        names.append(name)
    return names


def _write_run_files(score: RunScore, folder: Path, *, dpi: int) -> None:
    from utmr.compare import plots

    atomic_write_text(folder / "per_frame.csv", per_frame_csv(score))
    figures = {
        "per_frame.png": plots.per_frame_figure(score),
        "error_histogram.png": plots.error_histogram_figure(score),
        "error_scatter.png": plots.error_scatter_figure(score),
    }
    for name, figure in figures.items():
        atomic_write_bytes(folder / name, plots.figure_png(figure, dpi=dpi))


def write_report(
    scores: Sequence[RunScore],
    out_dir: str | os.PathLike,
    *,
    force: bool = False,
    reference: int = 0,
    dpi: int = 100,
) -> Path:
    """Write the report folder for one or several runs (see the module docstring); returns it.

    Refuses a non-empty ``out_dir`` unless ``force``; built atomically.
    """
    from utmr.compare import plots

    if not scores:
        raise ValueError("write_report needs at least one run")
    with atomic_directory(out_dir, force=force) as tmp:
        atomic_write_json(tmp / "summary.json", summary_dict(scores, reference=reference))
        atomic_write_text(tmp / "table.md", runs_table_markdown(scores, reference=reference))
        if len(scores) == 1:
            _write_run_files(scores[0], tmp, dpi=dpi)
        else:
            for score, name in zip(scores, _folder_names([s.label for s in scores])):
                (tmp / name).mkdir()
                _write_run_files(score, tmp / name, dpi=dpi)
            atomic_write_bytes(
                tmp / "runs_error.png", plots.figure_png(plots.runs_error_figure(scores), dpi=dpi)
            )
    return Path(out_dir)
