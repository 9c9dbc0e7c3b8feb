"""Comparison of detections with truth: matching, scoring, statistics, plots and the report.

The scoring API (no matplotlib needed) is re-exported here::

    from utmr.compare import score_run, score_frame, match_frame

Plots (:mod:`utmr.compare.plots`) and the report folder (:mod:`utmr.compare.report`) import
matplotlib and are imported from their modules. Nothing here imports Qt.
"""

from utmr.compare.matching import METHODS, FrameMatch, match_frame
from utmr.compare.scoring import (
    DEFAULT_CUTOFF_MM,
    FrameScore,
    Pairs,
    PerFrame,
    RunScore,
    Totals,
    check_comparable,
    score_frame,
    score_run,
)
from utmr.compare.statistics import ErrorStats, TestResult, error_stats, shapiro_wilk, welch_t_test

__all__ = [
    "DEFAULT_CUTOFF_MM",
    "METHODS",
    "ErrorStats",
    "FrameMatch",
    "FrameScore",
    "Pairs",
    "PerFrame",
    "RunScore",
    "TestResult",
    "Totals",
    "check_comparable",
    "error_stats",
    "match_frame",
    "score_frame",
    "score_run",
    "shapiro_wilk",
    "welch_t_test",
]
