"""Reproduce the thesis figures: ``granmodel figures`` (Chapter 2 homogeneous flows, Chapters 5, 6)."""
from __future__ import annotations

import logging
import time
from pathlib import Path

from granmodel.errors import InputError
from granmodel.figures import chapter2, chapter5, chapter6

log = logging.getLogger(__name__)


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


def _titles() -> dict:
    """number → short title, from the figure specifications."""
    titles = dict(chapter2.TITLES)
    for fig in chapter5.PROFILE_FIGURES:
        what = {"5.1": "T^½(z)", "5.2": "ν(z)", "5.3": "T^½(z)", "5.4": "ν(z)"}
        case = fig.title.split(": ", 1)[-1]
        for n in fig.numbers:
            others = [m for m in fig.numbers if m != n]
            titles[n] = f"profile {what.get(n, '')} for {', '.join(fig.cases)}; {case}".replace("  ", " ") + (
                f" (drawn with {', '.join(others)})" if others else "")
    titles.update({fig.number: fig.caption for fig in chapter5.SWEEP_FIGURES})
    titles["6.1"] = "velocity distribution T^½ P(C_n) at z = 3, θ = 0 (drawn with 6.3)"
    titles["6.3"] = "velocity distribution T^½ P(C_t) at z = 3, θ = 0 (drawn with 6.1)"
    pretty = {"T_sqrt": "T^½", "nu": "ν", "T_n": "T_n^½", "T_t": "T_t^½", "T_tau": "T_τ^½", "u_t": "u_t"}
    for numbers, keys, cases, _ in chapter6.PROFILES:
        # one panel per key; with one key more than figures, the first figure is T^½ and ν (Figs 6.5, 6.24, 6.30)
        own = ([keys[:2]] + [[k] for k in keys[2:]] if len(keys) == len(numbers) + 1 else [keys] * len(numbers))
        for n, shown in zip(numbers, own):
            others = [m for m in numbers if m != n]
            titles[n] = (f"profiles {', '.join(pretty.get(k, k) + '(z)' for k in shown)} for {', '.join(cases)}"
                         + (f" (drawn with {', '.join(others)})" if others else ""))
    titles.update({fig.number: fig.caption for fig in chapter6.SWEEPS})
    titles["6.38"] = "θ of the largest mass flow along t vs Δ_t"
    return titles


def figure_list() -> list:
    """[(number, short title)] of every figure ``make_figures`` draws, in order (``figures --list``)."""
    titles = _titles()
    return [(n, titles.get(n, "")) for n in figure_numbers()]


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


def figure_jobs() -> list:
    """Every figure number in the groups one run draws together (a profile pair such as 5.1/5.2, figures
    that share a sweep such as 6.15–6.17), the costliest chapter first: the units of work of
    ``make_figures(workers=N)``."""
    return chapter6.jobs() + chapter5.jobs() + [(n,) for n in chapter2.NUMBERS]


def _make_job(out: Path, numbers: list) -> tuple:
    """One job in a worker process: (its failed points, its wall time)."""
    t0 = time.perf_counter()
    return make_figures(out, only=numbers, progress=False), time.perf_counter() - t0


def make_figures(out: Path, only=None, progress: bool = True, workers: int | None = None) -> list:
    """Write each figure as PNG + JSON into ``out``; return the failed points (each also logged as a
    warning).  Progress: one INFO record per figure on this package's loggers ("Fig 5.5: wrote
    …/fig5_5.png, …/fig5_5.json (2.3 s)").

    ``only``: figure numbers to make (all if None); an unknown number is an :class:`InputError`
    raised before anything is computed or written.  ``workers``: draw the :func:`figure_jobs` on a pool of
    that many processes (each builds and caches its own compiled problems; the files are the same as a
    serial run's, one job per group, logged as each job finishes)."""
    only = check_only(only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if workers is not None and workers > 1:
        return _make_on_pool(out, only, workers)
    failures = chapter2.make(out, only) + chapter5.make(out, only, progress) + chapter6.make(out, only, progress)
    for item in failures:
        log.warning("failed: %s", item)
    return failures


def _make_on_pool(out: Path, only, workers: int) -> list:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    wanted = [[n for n in job if only is None or n in only] for job in figure_jobs()]
    wanted = [job for job in wanted if job]
    failures = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [(job, pool.submit(_make_job, out, job)) for job in wanted]
        for job, future in futures:  # in job order: the same failures list as a serial run, reordered by job
            failed, seconds = future.result()
            log.info("Figs %s: written in a worker (%.1f s)", "/".join(job), seconds)
            failures += failed
    for item in failures:
        log.warning("failed: %s", item)
    return failures
