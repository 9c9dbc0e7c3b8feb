"""Tests for utmr.compare.statistics, checked by hand and against scipy on fixed data."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from utmr.compare.statistics import error_stats, shapiro_wilk, welch_t_test

# Fixed errors (mm): a right-skewed sample and a roughly symmetric one.
SKEWED = np.array([0.1, 0.15, 0.2, 0.2, 0.25, 0.3, 0.3, 0.35, 0.4, 0.5, 0.6, 0.8, 1.2, 2.5, 4.8])
SYMMETRIC = np.array([1.9, 2.1, 2.0, 1.8, 2.2, 2.05, 1.95, 2.3, 1.7, 2.0, 2.15, 1.85])


def test_error_stats_by_hand():
    s = error_stats([1.0, 2.0, 3.0, 4.0], [1.0, -1.0, 2.0, 2.0], [0.0, 1.0, 1.0, 2.0])
    assert s.n == 4
    assert s.mean_mm == 2.5
    assert s.sd_mm == pytest.approx(math.sqrt(5.0 / 3.0))
    assert s.rms_mm == pytest.approx(math.sqrt(7.5))
    assert s.median_mm == 2.5
    assert s.p95_mm == pytest.approx(3.85)
    assert s.max_mm == 4.0
    assert s.bias_dx_mm == 1.0 and s.bias_dy_mm == 1.0
    assert s.bias_mm == pytest.approx(math.sqrt(2.0))


def test_error_stats_few_values():
    none = error_stats([], [], [])
    assert none.n == 0 and all(
        math.isnan(v) for v in (none.mean_mm, none.sd_mm, none.rms_mm, none.p95_mm, none.bias_mm)
    )
    one = error_stats([2.0], [2.0], [0.0])
    assert one.mean_mm == 2.0 and math.isnan(one.sd_mm) and one.bias_dx_mm == 2.0


@pytest.mark.parametrize("data", [SKEWED, SYMMETRIC])
def test_shapiro_wilk_matches_scipy(data):
    result = shapiro_wilk(data)
    expected = stats.shapiro(data)
    assert result.ran and result.name == "Shapiro–Wilk" and result.n == (data.size,)
    assert result.statistic == pytest.approx(expected.statistic, rel=1e-12)
    assert result.p_value == pytest.approx(expected.pvalue, rel=1e-12)


def test_shapiro_wilk_sentences():
    skewed = shapiro_wilk(SKEWED)
    assert skewed.p_value < 0.05
    assert "probably not normally distributed" in skewed.sentence
    assert skewed.sentence.startswith("p < 0.001") or skewed.sentence.startswith("p = ")
    symmetric = shapiro_wilk(SYMMETRIC)
    assert symmetric.p_value >= 0.05
    assert "no reason to doubt normality" in symmetric.sentence
    assert f"p = {symmetric.p_value:.3f}" in symmetric.sentence


@pytest.mark.parametrize(
    "data, reason",
    [([], "needs at least 3 errors, have 0"), ([1.0, 2.0], "needs at least 3 errors, have 2"),
     ([1.5, 1.5, 1.5, 1.5], "all errors are equal")],
)
def test_shapiro_wilk_skips_with_reason(data, reason):
    result = shapiro_wilk(data)
    assert not result.ran and result.skipped == reason
    assert math.isnan(result.p_value) and math.isnan(result.statistic)
    assert reason in result.sentence


def test_welch_by_hand_and_against_scipy():
    # Means 3 and 5, both variances 2.5, n 5: t = -2 / sqrt(0.5 + 0.5) = -2, df = 8.
    a, b = [1.0, 2.0, 3.0, 4.0, 5.0], [3.0, 4.0, 5.0, 6.0, 7.0]
    result = welch_t_test(a, b, names=("first", "second"))
    assert result.statistic == pytest.approx(-2.0)
    assert result.p_value == pytest.approx(2 * stats.t.sf(2.0, 8))
    assert result.n == (5, 5)
    assert "second's mean error is 2.00 mm higher than first's" in result.sentence
    assert "do not show a real difference" in result.sentence


@pytest.mark.parametrize("a, b", [(SKEWED, SYMMETRIC), (SYMMETRIC, SYMMETRIC + 0.3), (SKEWED[:5], SYMMETRIC)])
def test_welch_matches_scipy(a, b):
    result = welch_t_test(a, b)
    expected = stats.ttest_ind(a, b, equal_var=False)
    assert result.statistic == pytest.approx(expected.statistic, rel=1e-12)
    assert result.p_value == pytest.approx(expected.pvalue, rel=1e-12)


def test_welch_significant_sentence():
    result = welch_t_test(SYMMETRIC, SYMMETRIC + 1.0, names=("A", "B"))
    assert result.p_value < 0.001
    assert result.sentence.startswith("p < 0.001")
    assert "B's mean error is 1.00 mm higher than A's" in result.sentence
    assert "very probably differ" in result.sentence
    lower = welch_t_test(SYMMETRIC + 1.0, SYMMETRIC, names=("A", "B"))
    assert "B's mean error is 1.00 mm lower than A's" in lower.sentence


@pytest.mark.parametrize(
    "a, b, reason",
    [([1.0], [1.0, 2.0], "needs at least 2 errors in each run, have 1 and 2"),
     ([1.0, 1.0], [2.0, 2.0, 2.0], "both runs have no spread")],
)
def test_welch_skips_with_reason(a, b, reason):
    result = welch_t_test(a, b)
    assert not result.ran and reason in result.skipped and math.isnan(result.p_value)
    assert reason in result.sentence
