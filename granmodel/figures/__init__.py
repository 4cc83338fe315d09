"""Reproduce the thesis figures: ``granmodel figures`` (Chapter 2 homogeneous flows, Chapters 5, 6)."""
from __future__ import annotations

from pathlib import Path

from granmodel.figures import chapter2, chapter5, chapter6


def make_figures(out: Path, only=None, progress: bool = True) -> list:
    """Write each figure as PNG + JSON into ``out``; return the failed points (printed too)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    failures = chapter2.make(out, only) + chapter5.make(out, only, progress) + chapter6.make(out, only, progress)
    for item in failures:
        print(f"failed: {item}")
    return failures
