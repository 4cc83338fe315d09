"""Discrete-element (DEM) simulations of a granmodel Problem on LAMMPS (optional extra ``dem``).

    >>> from granmodel import Problem
    >>> from granmodel.dem import DEMOptions, build, run          # doctest: +SKIP
    >>> setup = build(Problem.from_file("examples/fig5_1.yaml"), {"frequency": 5})
    >>> print(setup.input_text())                                # a complete LAMMPS input
    >>> result = run(problem, {"frequency": 5}, out_dir="dem-out")  # needs: pip install "granmodel[dem]"

``builder`` maps the problem onto LAMMPS (pure Python), ``analysis`` turns snapshots into the theory's
profiles and summary, ``runner`` drives the lammps module (serial, or ``ranks`` MPI ranks through
``worker``), ``engine`` finds LAMMPS and its MPI library,
``cli`` adds the ``dem`` and ``compare`` commands.  Conventions: ``docs/dem.md``.
"""
from granmodel.dem.builder import DEMOptions, DEMSetup, build, describe
from granmodel.dem.engine import INSTALL_HINT, LammpsUnavailableError, available


def run(problem, options=None, out_dir="dem-out", progress=True, resume=True, ranks=1):
    """Build and run the DEM of ``problem`` (on ``ranks`` MPI ranks); writes ``out_dir/result.json`` when complete."""
    from granmodel.dem.runner import run as _run

    return _run(problem, options, out_dir, progress=progress, resume=resume, ranks=ranks)


__all__ = ["DEMOptions", "DEMSetup", "INSTALL_HINT", "LammpsUnavailableError", "available", "build", "describe",
           "run"]
