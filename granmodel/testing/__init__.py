"""Validation harness for plugins: Hypothesis strategies and ``check_closure`` / ``check_boundary``."""
from granmodel.testing.checks import PropertyResult, Report, check_boundary, check_closure
from granmodel.testing.models import check_model

__all__ = ["PropertyResult", "Report", "check_boundary", "check_closure", "check_model"]
