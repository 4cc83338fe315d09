"""granmodel's exception types: one small hierarchy, so that callers (and the CLI) can tell bad input
from physics without a steady state, an unconverged solve and a failed write.

    GranmodelError
    ├── InputError          (also ValueError)  a field or option violates a constraint; the message names both
    │   ├── UnknownPluginError (also KeyError) a name no installed plugin registers
    │   └── ModelMismatchError                 the chosen model cannot solve this problem / closure
    ├── NoSteadyStateError  (also ValueError)  the inputs admit no steady thermalised state
    ├── NotConvergedError   (also RuntimeError) raised only where a converged answer is required
    └── OutputError         (also OSError)     a result could not be written (nothing was damaged)
"""
from __future__ import annotations


class GranmodelError(Exception):
    """Base of every error granmodel raises on purpose."""


class InputError(GranmodelError, ValueError):
    """A field or option violates a constraint (the message names the field and the constraint)."""


class UnknownPluginError(InputError, KeyError):
    """A name that no installed plugin registers."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ModelMismatchError(InputError):
    """A problem that the chosen model cannot solve (closure capabilities, inputs outside its range)."""


class NoSteadyStateError(GranmodelError, ValueError):
    """The inputs admit no steady thermalised state (e.g. no dissipation anywhere)."""


class NotConvergedError(GranmodelError, RuntimeError):
    """A solve that had to converge did not (the message says where it stopped)."""


class OutputError(GranmodelError, OSError):
    """A result could not be written; any existing file at the target is left as it was."""
