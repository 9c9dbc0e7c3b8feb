"""Figures of a comparison (matplotlib, Agg, no pyplot state).

Each function returns a :class:`matplotlib.figure.Figure` that a report saves as PNG
(:func:`figure_png`) and the GUI can embed in its own canvas. Offsets are detection minus truth
in mm: dx along x (columns, + = right), dy along y (rows, + = down, drawn downwards as in the
image).
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from utmr.compare.scoring import RunScore

TRUE_COLOUR = "#222222"
CORRECT_COLOUR = "#2ca02c"
INCORRECT_COLOUR = "#d62728"
ERROR_COLOUR = "#1f77b4"


def _new_figure(size: tuple[float, float]) -> Figure:
    figure = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def per_frame_figure(score: RunScore) -> Figure:
    """Per frame: number of true, correct and incorrect points (top) and mean error in mm
    (bottom), as in the thesis's results figure. Lines in that order; frames without a pair
    leave a gap in the error line."""
    table = score.per_frame
    figure = _new_figure((8.0, 5.0))
    counts, errors = figure.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    counts.plot(table.frame, table.n_truth, "-", color=TRUE_COLOUR, lw=4, alpha=0.35, label="true")
    counts.plot(table.frame, table.n_correct, "-o", color=CORRECT_COLOUR, ms=3, label="correct")
    counts.plot(
        table.frame, table.n_incorrect, "-o", color=INCORRECT_COLOUR, ms=3, label="incorrect"
    )
    counts.set_ylabel("points")
    counts.yaxis.set_major_locator(MaxNLocator(integer=True))
    counts.set_title(f"{score.label}: per frame ({score.method}, cutoff {score.cutoff_mm:g} mm)")
    counts.legend(loc="upper right", fontsize="small")
    counts.grid(alpha=0.3)
    errors.plot(table.frame, table.mean_error_mm, "-o", color=ERROR_COLOUR, ms=3, label="mean error")
    errors.set_ylabel("mean error (mm)")
    errors.set_xlabel("frame")
    errors.set_ylim(bottom=0)
    errors.grid(alpha=0.3)
    return figure


def error_histogram_figure(score: RunScore, *, bins: int = 20) -> Figure:
    """Histogram of the matched-pair errors in mm over ``[0, cutoff]`` in ``bins`` bins, with
    the mean and median as vertical lines."""
    figure = _new_figure((6.0, 4.0))
    axes = figure.subplots()
    errors = score.pairs.error_mm
    axes.hist(errors, bins=np.linspace(0.0, score.cutoff_mm, bins + 1), color=ERROR_COLOUR, alpha=0.8)
    if errors.size:
        axes.axvline(score.error.mean_mm, color="k", ls="-", label=f"mean {score.error.mean_mm:.2f} mm")
        axes.axvline(
            score.error.median_mm, color="k", ls="--", label=f"median {score.error.median_mm:.2f} mm"
        )
        axes.legend(fontsize="small")
    else:
        axes.text(0.5, 0.5, "no matched pairs", transform=axes.transAxes, ha="center")
    axes.set_xlabel("localisation error (mm)")
    axes.set_ylabel("pairs")
    axes.set_title(f"{score.label}: error over {errors.size} matched pairs")
    return figure


def error_scatter_figure(score: RunScore) -> Figure:
    """Scatter of the offsets (dx, dy) in mm of every matched pair, the bias (mean offset) as a
    cross and arrow from the origin, and the cutoff circle. dy grows downwards."""
    figure = _new_figure((5.5, 5.5))
    axes = figure.subplots()
    pairs = score.pairs
    axes.scatter(pairs.dx_mm, pairs.dy_mm, s=10, color=ERROR_COLOUR, alpha=0.6, label="pairs")
    axes.add_patch(Circle((0.0, 0.0), score.cutoff_mm, fill=False, ls=":", color="grey"))
    axes.axhline(0.0, color="grey", lw=0.5)
    axes.axvline(0.0, color="grey", lw=0.5)
    if pairs.error_mm.size:
        bx, by = score.error.bias_dx_mm, score.error.bias_dy_mm
        axes.annotate(
            "", xy=(bx, by), xytext=(0.0, 0.0), arrowprops={"arrowstyle": "->", "color": "k"}
        )
        axes.plot(
            [bx], [by], "x", color="k", ms=10, mew=2,
            label=f"bias ({bx:+.2f}, {by:+.2f}) mm, |bias| {score.error.bias_mm:.2f} mm",
        )
        axes.legend(loc="upper right", fontsize="small")
    limit = score.cutoff_mm * 1.05
    axes.set_xlim(-limit, limit)
    axes.set_ylim(limit, -limit)
    axes.set_aspect("equal")
    axes.set_xlabel("dx (mm, + = right)")
    axes.set_ylabel("dy (mm, + = down)")
    axes.set_title(f"{score.label}: offset detection − truth")
    return figure


def runs_error_figure(scores: Sequence[RunScore]) -> Figure:
    """Box plot of the errors in mm of several runs, one box per run in the given order."""
    figure = _new_figure((max(4.0, 1.2 * len(scores) + 2.0), 4.0))
    axes = figure.subplots()
    data = [s.pairs.error_mm for s in scores]
    axes.boxplot(data, tick_labels=[s.label for s in scores], showmeans=True)
    axes.set_ylabel("localisation error (mm)")
    axes.set_title("error per run")
    axes.grid(alpha=0.3, axis="y")
    return figure


def figure_png(figure: Figure, *, dpi: int = 100) -> bytes:
    """The figure as PNG bytes."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
