"""Finding and starting LAMMPS (the optional ``dem`` extra).

The PyPI ``lammps`` wheel links against MPI's shared library ``libmpi.so.12`` but does not ship
it; the ``mpich`` wheel does, in its own ``lib`` folder, where the dynamic loader does not look.
:func:`import_lammps` therefore loads that library first with ``RTLD_GLOBAL`` (so the symbols are
there when ``liblammps.so`` is opened) and only then imports ``lammps``.  Setting
``LD_LIBRARY_PATH`` to the folder before Python starts works too; the preload makes it unnecessary.

For ``--mpi N`` the same wheel's ``mpiexec`` (MPICH's Hydra launcher, ``bin/mpiexec`` of the
``mpich`` distribution) starts N Python processes, each opening LAMMPS on ``MPI_COMM_WORLD``; the
launcher must belong to the MPI library LAMMPS loads, so :func:`find_mpiexec` prefers the wheel's.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import sys

from granmodel.errors import GranmodelError

INSTALL_HINT = 'pip install "granmodel[dem]"   (or: pip install lammps mpich)'
_MPI_LIBRARY = "libmpi.so.12"
_MPIEXEC = "mpiexec"


class LammpsUnavailableError(GranmodelError, ImportError):
    """The lammps Python module (or the MPI library it needs) cannot be loaded."""


def _preload_mpi() -> str | None:
    """Load libmpi from the installed ``mpich`` wheel, if there is one; return its path."""
    try:
        from importlib import metadata

        dist = metadata.distribution("mpich")
    except Exception:  # noqa: BLE001 - no mpich wheel: the system loader may still find an MPI
        return None
    for f in dist.files or ():
        if str(f).endswith(_MPI_LIBRARY):
            path = os.path.realpath(str(dist.locate_file(f)))
            if os.path.exists(path):
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
                return path
    return None


_MODULE = None


def import_lammps():
    """The ``lammps`` module, ready to use, or :class:`LammpsUnavailableError` with the install command."""
    global _MODULE
    if _MODULE is not None:
        return _MODULE
    try:
        _preload_mpi()
        import lammps
    except (ImportError, OSError) as exc:
        raise LammpsUnavailableError(
            f"the DEM needs the LAMMPS Python module with MPI's library ({exc}); install it with: {INSTALL_HINT}"
        ) from exc
    _MODULE = lammps
    return lammps


def available() -> bool:
    """True when LAMMPS with the GRANULAR package can be started here."""
    try:
        lmp = new_instance()
    except LammpsUnavailableError:
        return False
    try:
        return bool(lmp.has_package("GRANULAR"))
    finally:
        lmp.close()


def new_instance(log: str | None = None):
    """A serial LAMMPS instance that prints nothing (its log goes to ``log`` if given)."""
    lammps = import_lammps()
    args = ["-nocite", "-screen", "none", "-log", log or "none"]
    try:
        return lammps.lammps(cmdargs=args)
    except Exception as exc:  # noqa: BLE001 - the shared library failed to start
        raise LammpsUnavailableError(f"LAMMPS could not start ({exc}); install it with: {INSTALL_HINT}") from exc


def find_mpiexec() -> str | None:
    """The ``mpiexec`` of the installed ``mpich`` wheel, else one next to this Python, else on PATH."""
    try:
        from importlib import metadata

        dist = metadata.distribution("mpich")
        for f in dist.files or ():
            if str(f).replace("\\", "/").endswith("bin/" + _MPIEXEC):
                path = os.path.realpath(str(dist.locate_file(f)))
                if os.access(path, os.X_OK):
                    return path
    except Exception:  # noqa: BLE001 - no mpich wheel
        pass
    here = shutil.which(_MPIEXEC, path=os.path.dirname(sys.executable))
    return here or shutil.which(_MPIEXEC)


def mpi_launcher() -> str:
    """``find_mpiexec()`` or :class:`LammpsUnavailableError` saying why ``--mpi`` cannot run here."""
    lmp = new_instance()
    try:
        mpi = bool(lmp.has_mpi_support)
    finally:
        lmp.close()
    if not mpi:
        raise LammpsUnavailableError("--mpi needs a LAMMPS built with MPI; this one is serial (run without --mpi, "
                                     f"or install the MPI build: {INSTALL_HINT})")
    path = find_mpiexec()
    if path is None:
        raise LammpsUnavailableError("--mpi needs 'mpiexec' of the MPI library LAMMPS loads and none was found "
                                     f"(the mpich wheel provides it: {INSTALL_HINT})")
    return path
