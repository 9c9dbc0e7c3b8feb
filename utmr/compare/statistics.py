"""Error statistics and the two tests of the thesis's results table, with plain-language readings.

Errors are distances in mm between matched truth and detection points; offsets ``dx``/``dy``
are detection minus truth in mm along x (columns, + = right) and y (rows, + = down).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 0.05


@dataclass(frozen=True)
class ErrorStats:
    """Localisation error over matched pairs, in mm. NaN where there are too few pairs.

    ``sd_mm`` is the sample standard deviation (ddof 1), ``p95_mm`` the 95th percentile (linear
    interpolation), ``bias_dx_mm``/``bias_dy_mm`` the mean offset (detection minus truth) and
    ``bias_mm`` its length.
    """

    n: int
    mean_mm: float
    sd_mm: float
    rms_mm: float
    median_mm: float
    p95_mm: float
    max_mm: float
    bias_dx_mm: float
    bias_dy_mm: float
    bias_mm: float


def error_stats(error_mm, dx_mm, dy_mm) -> ErrorStats:
    """Summary of matched-pair errors: ``error_mm``, ``dx_mm``, ``dy_mm`` are ``(n,)`` in mm."""
    e = np.asarray(error_mm, dtype=np.float64).ravel()
    dx = np.asarray(dx_mm, dtype=np.float64).ravel()
    dy = np.asarray(dy_mm, dtype=np.float64).ravel()
    n = int(e.size)
    if n == 0:
        nan = math.nan
        return ErrorStats(0, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    bias_dx, bias_dy = float(dx.mean()), float(dy.mean())
    return ErrorStats(
        n=n,
        mean_mm=float(e.mean()),
        sd_mm=float(e.std(ddof=1)) if n > 1 else math.nan,
        rms_mm=float(np.sqrt(np.mean(e * e))),
        median_mm=float(np.median(e)),
        p95_mm=float(np.percentile(e, 95)),
        max_mm=float(e.max()),
        bias_dx_mm=bias_dx,
        bias_dy_mm=bias_dy,
        bias_mm=float(math.hypot(bias_dx, bias_dy)),
    )


@dataclass(frozen=True)
class TestResult:
    """A statistical test's outcome. When the test could not run, ``statistic`` and
    ``p_value`` are NaN and ``skipped`` says why. ``sentence`` reads the result for a
    non-statistician."""

    __test__ = False  # not a pytest test class

    name: str
    statistic: float
    p_value: float
    n: tuple[int, ...]
    skipped: str | None
    sentence: str

    @property
    def ran(self) -> bool:
        return self.skipped is None


def _p_text(p: float) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def _chance_text(p: float, *, rare: bool = False) -> str:
    percent = 100.0 * p
    if percent < 0.1:
        return "less than 0.1% of the time"
    prefix = "only about" if rare else "about"
    if percent < 10:
        return f"{prefix} {percent:.1f}% of the time"
    return f"{prefix} {percent:.0f}% of the time"


def shapiro_wilk(values, *, alpha: float = ALPHA) -> TestResult:
    """Shapiro–Wilk test of normality of ``values`` (e.g. errors in mm); needs 3 or more values
    that are not all equal."""
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    name = "Shapiro–Wilk"
    nan = math.nan
    if x.size < 3:
        reason = f"needs at least 3 errors, have {x.size}"
        return TestResult(name, nan, nan, (int(x.size),), reason, f"Normality not tested: {reason}.")
    if np.ptp(x) == 0:
        reason = "all errors are equal"
        return TestResult(name, nan, nan, (int(x.size),), reason, f"Normality not tested: {reason}.")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = stats.shapiro(x)
    w, p = float(result.statistic), float(result.pvalue)
    if p < alpha:
        sentence = (
            f"{_p_text(p)}: if the errors came from a normal (bell-shaped) distribution, a sample "
            f"this far from bell-shaped would turn up {_chance_text(p, rare=True)}, so they are probably "
            f"not normally distributed (mean and SD describe them less well than median and 95th "
            f"percentile)."
        )
    else:
        sentence = (
            f"{_p_text(p)}: a sample like this would be common if the errors were normally "
            f"distributed, so the data give no reason to doubt normality (this does not prove it)."
        )
    return TestResult(name, w, p, (int(x.size),), None, sentence)


def welch_t_test(a, b, *, alpha: float = ALPHA, names: tuple[str, str] = ("run A", "run B")) -> TestResult:
    """Welch's two-sample t-test (unequal variances) on the means of ``a`` and ``b`` (e.g. the
    errors in mm of two runs); needs 2 or more values in each and some spread."""
    x = np.asarray(a, dtype=np.float64).ravel()
    y = np.asarray(b, dtype=np.float64).ravel()
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    name = "Welch t-test"
    nan = math.nan
    n = (int(x.size), int(y.size))
    first, second = names
    reason = None
    if x.size < 2 or y.size < 2:
        reason = f"needs at least 2 errors in each run, have {x.size} and {y.size}"
    elif np.ptp(x) == 0 and np.ptp(y) == 0:
        reason = "both runs have no spread in their errors"
    if reason:
        return TestResult(name, nan, nan, n, reason, f"Means not compared: {reason}.")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = stats.ttest_ind(x, y, equal_var=False)
    t, p = float(result.statistic), float(result.pvalue)
    diff = float(y.mean() - x.mean())
    if abs(diff) < 0.005:
        change = f"{first} and {second} have the same mean error to 0.01 mm"
    else:
        direction = "higher" if diff > 0 else "lower"
        change = f"{second}'s mean error is {abs(diff):.2f} mm {direction} than {first}'s"
    if p < alpha:
        sentence = (
            f"{_p_text(p)}: {change}; if both runs really had the same mean error, a difference "
            f"this large would arise by chance {_chance_text(p, rare=True)}, so the runs very probably "
            f"differ."
        )
    else:
        sentence = (
            f"{_p_text(p)}: {change}, but a difference this large would arise by chance "
            f"{_chance_text(p)} even with equal mean errors, so the data do not show a real "
            f"difference."
        )
    return TestResult(name, t, p, n, None, sentence)
