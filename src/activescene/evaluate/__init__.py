"""Evaluation: metrics with bootstrap intervals, thesis-style tables."""

from activescene.evaluate.metrics import bootstrap_interval, summarize
from activescene.evaluate.report import evaluate_run, markdown_tables, write_report

__all__ = ["bootstrap_interval", "evaluate_run", "markdown_tables", "summarize", "write_report"]
