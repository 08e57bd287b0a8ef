"""Markdown report of a results folder: tables, the §9 claims, the §4 finding and figures.

Reads only the results folder (:mod:`benchmarks.results`, :mod:`benchmarks.metrics`,
:mod:`benchmarks.series`); the equations are those of docs/model.md.

Entry point: :func:`reports.report.build_report` (``twsbr-bench report``).
"""

from reports.report import build_report

__all__ = ["build_report"]
