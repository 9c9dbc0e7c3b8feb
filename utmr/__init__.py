"""utmr: a workbench for MR-guided endovascular intervention research.

Top-level modules hold what every part shares and that needs no Qt: reading scans
(:mod:`utmr.scan`), points files (:mod:`utmr.points`), atomic writes
(:mod:`utmr.atomic`), the synthetic phantom (:mod:`utmr.phantom`), conversion
(:mod:`utmr.convert`) and the command line (:mod:`utmr.cli`).
"""

__version__ = "0.1.0"
