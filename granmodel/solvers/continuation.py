"""Natural-parameter continuation: reach a hard problem through a chain of easier ones."""
from __future__ import annotations

from collections.abc import Callable

from granmodel.solvers.newton import NewtonResult


def geometric_continuation(step: Callable, start: NewtonResult, value: float, target: float, factor: float,
                           regrow: Callable[[float], float] | None = None, min_factor: float = 1.001,
                           max_steps: int = 200, first_step: float = 0.0):
    """Grow a parameter geometrically from ``value`` (solved: ``start``) to ``target``.

    Each step tries ``min(target, max(value·factor, first_step))`` with ``step(x, value) -> NewtonResult``
    from the last converged unknowns.  A failed step square-roots the factor (given up below
    ``min_factor``); a converged one sets it to ``regrow(factor)`` (unchanged if None).
    Returns (the last converged result, the value it solves, the number of steps).
    """
    res, steps = start, 0
    while res.converged and value < target and steps < max_steps and factor >= min_factor:
        trial_value = min(target, max(value * factor, first_step))
        trial = step(res.x, trial_value)
        steps += 1
        if trial.converged:
            res, value = trial, trial_value
            if regrow is not None:
                factor = regrow(factor)
        else:
            factor = factor ** 0.5
    return res, value, steps
