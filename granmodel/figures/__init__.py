"""Reproduce the thesis figures: ``granmodel figures`` (Chapter 2 homogeneous flows, Chapters 5, 6)."""
from __future__ import annotations

from pathlib import Path

from granmodel.errors import InputError
from granmodel.figures import chapter2, chapter5, chapter6


def _key(number: str) -> tuple:
    return tuple(int(part) if part.isdigit() else part for part in number.split("."))


def figure_numbers() -> list:
    """Every figure number ``make_figures(only=...)`` knows, in order."""
    numbers = set(chapter2.NUMBERS)
    numbers |= {n for fig in chapter5.PROFILE_FIGURES for n in fig.numbers}
    numbers |= {fig.number for fig in chapter5.SWEEP_FIGURES}
    numbers |= {"6.1", "6.3", "6.38"} | {n for spec in chapter6.PROFILES for n in spec[0]}
    numbers |= {fig.number for fig in chapter6.SWEEPS}
    return sorted(numbers, key=_key)


def check_only(only) -> list | None:
    """``only`` as a list of known figure numbers; :class:`InputError` listing the valid ones otherwise."""
    if only is None:
        return None
    only = [str(n).strip() for n in only if str(n).strip()]
    valid = figure_numbers()
    unknown = [n for n in only if n not in valid]
    if unknown or not only:
        what = f"unknown figure number(s) {', '.join(unknown)}" if unknown else "no figure number given"
        raise InputError(f"figures --only: {what}; valid: {', '.join(valid)}")
    return only


def make_figures(out: Path, only=None, progress: bool = True) -> list:
    """Write each figure as PNG + JSON into ``out``; return the failed points (printed too).

    ``only``: figure numbers to make (all if None); an unknown number is an :class:`InputError`
    raised before anything is computed or written."""
    only = check_only(only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    failures = chapter2.make(out, only) + chapter5.make(out, only, progress) + chapter6.make(out, only, progress)
    for item in failures:
        print(f"failed: {item}")
    return failures
