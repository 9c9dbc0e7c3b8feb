"""The PyQt5 workbench: main window, pages, the shared image view and the background workers.

Only this package and the labeller's widgets import Qt; everything they show comes from the
Qt-free modules (:mod:`utmr.scan`, :mod:`utmr.points`, :mod:`utmr.pipeline`, :mod:`utmr.compare`).
"""
