"""Native (C) code for the CasADi functions evaluated at every Newton step and every summary point.

CasADi evaluates an SX function in its virtual machine, one instruction at a time.  The same function
generated as C (``casadi.CodeGenerator``) and compiled by the machine's C compiler runs 3–15× faster for
the functions here (one collocation interval's rows and Jacobian; the summary's point functions).  Only
functions that do not depend on the mesh are compiled — they are mapped over the intervals or points by
CasADi — so one compilation serves every mesh, refinement and parameter value, and it is kept on disk:

* the key is a SHA-256 of the function's serialisation, CasADi's version, the compiler flags and the
  platform (OS and machine: a cache directory shared by the nodes of a cluster may hold libraries of
  several), not the compiler (a library any compiler built does the same operations);
* a library that does not load (damaged, or not a library) is compiled again once, in place;
* the library lies in :func:`cache_directory` (``$GRANMODEL_CACHE_DIR``, else ``$XDG_CACHE_HOME/granmodel``,
  else ``~/.cache/granmodel``), under ``native/<key>.so``; it is written to a temporary name and moved into
  place, so that a process never loads a half-written library and two processes compiling the same
  function at once both succeed;
* only SX functions up to :data:`MAX_INSTRUCTIONS` instructions (:func:`eligible`);
* ``-ffp-contract=off``: no fused multiply–adds, so the compiled code does the VM's operations in the VM's
  order (tests/test_native.py: residuals, Jacobians and summaries agree with the VM to round-off).

The mode (:func:`mode`, :func:`use`): ``"auto"`` (default) compiles where a C compiler is found
(``$CC``, else ``cc``, else ``gcc``) and falls back to the VM with one warning per function if compiling
fails; ``"always"`` raises :class:`NativeCodeError` instead; ``"never"`` uses the VM only.  The mode
changes how fast a result comes, never the result; it is read from ``$GRANMODEL_NATIVE_CODE`` at import
and can be set in code with :func:`use` (also as a context manager).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import casadi as ca

MODES = ("auto", "always", "never")
FLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")
MAX_INSTRUCTIONS = 60_000  # larger SX functions stay in the VM: gcc's time grows faster than their size
COMPILE_TIMEOUT_S = 900


class NativeCodeError(RuntimeError):
    """A function could not be compiled in mode 'always' (the compiler's message is in the text)."""


def _mode_from_environment() -> str:
    value = os.environ.get("GRANMODEL_NATIVE_CODE", "auto").strip().lower()
    if value not in MODES:
        raise ValueError(f"GRANMODEL_NATIVE_CODE must be one of {', '.join(MODES)}, got {value!r}")
    return value


_state = {"mode": _mode_from_environment()}
_loaded: dict = {}  # key -> the loaded Function, or None where compiling failed (mode 'auto')
_lock = threading.Lock()


def mode() -> str:
    """The current mode: 'auto', 'always' or 'never' (module docstring)."""
    return _state["mode"]


class use(contextlib.ContextDecorator):
    """Set the mode: ``native.use("never")`` for the rest of the process, or ``with native.use("never"):``
    for a block (the previous mode is restored on leaving it)."""

    def __init__(self, new_mode: str):
        if new_mode not in MODES:
            raise ValueError(f"native code mode must be one of {', '.join(MODES)}, got {new_mode!r}")
        self.previous = _state["mode"]
        _state["mode"] = new_mode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        _state["mode"] = self.previous
        return False


def compiler() -> str | None:
    """The C compiler used: ``$CC``, else ``cc``, else ``gcc`` on the PATH; None if there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc) or cc
    return shutil.which("cc") or shutil.which("gcc")


def cache_directory() -> Path:
    """Where compiled libraries are kept (module docstring)."""
    root = os.environ.get("GRANMODEL_CACHE_DIR")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "granmodel"


def key(function: ca.Function) -> str:
    """The cache key of ``function`` (module docstring)."""
    digest = hashlib.sha256()
    for part in (function.serialize(), ca.__version__, " ".join(FLAGS), sys.platform, platform.machine()):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:32]


def _build(function: ca.Function, cc: str, library: Path) -> None:
    """Generate C for ``function`` and compile it into ``library`` (atomically: temporary name, then move)."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-") as work:
        name = f"{function.name()}_{library.stem}"
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        generator.add(function)
        generator.generate(work + os.sep)
        target = Path(work) / f"{name}.so"
        run = subprocess.run([cc, *FLAGS, str(Path(work) / f"{name}.c"), "-o", str(target), "-lm"],
                             capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
        if run.returncode != 0:
            raise NativeCodeError(f"{cc} failed on {function.name()} (exit {run.returncode}): "
                                  f"{run.stderr.strip()[-2000:]}")
        os.replace(target, library)


def eligible(function: ca.Function) -> bool:
    """Whether ``function`` is compiled at all: an SX function of at most :data:`MAX_INSTRUCTIONS`
    instructions.  MX functions (the walls' quadrature as vector operations) are not: their generated code
    unrolls every node of the rule, and one such function kept gcc busy for minutes with 4 GB."""
    return function.is_a("SXFunction") and function.n_instructions() <= MAX_INSTRUCTIONS


def compiled(function: ca.Function, current: str | None = None) -> ca.Function:
    """``function`` as native code where the mode allows and it is :func:`eligible` (else ``function``
    itself, also in mode 'always'): the same inputs and outputs, loaded from the disk cache or compiled into
    it on first use."""
    current = mode() if current is None else current
    if current == "never" or not eligible(function):
        return function
    cc = compiler()
    if cc is None:
        if current == "always":
            raise NativeCodeError("native code mode 'always' but no C compiler found ($CC, cc, gcc)")
        return function
    k = key(function)
    with _lock:
        if k in _loaded:
            loaded = _loaded[k]
            if loaded is None and current == "always":
                raise NativeCodeError(f"{function.name()} failed to compile earlier in this process")
            return function if loaded is None else loaded
        library = cache_directory() / "native" / f"{k}.so"
        try:
            if not library.exists():
                _build(function, cc, library)
            try:
                loaded = ca.external(function.name(), str(library))
            except RuntimeError:  # a damaged library: compiled again, once
                _build(function, cc, library)
                loaded = ca.external(function.name(), str(library))
        except (OSError, RuntimeError, subprocess.SubprocessError) as err:
            if current == "always":
                raise NativeCodeError(f"native code for {function.name()}: {err}") from err
            warnings.warn(f"granmodel: {function.name()} runs in CasADi's virtual machine: native code "
                          f"failed ({err})", RuntimeWarning, stacklevel=2)
            _loaded[k] = None
            return function
        _loaded[k] = loaded
        return loaded
