"""Native (C) code for the CasADi functions evaluated at every Newton step and every summary point.

CasADi evaluates an SX function in its virtual machine, one instruction at a time.  The same function
generated as C (``casadi.CodeGenerator``) and compiled by the machine's C compiler runs 3–15× faster for
the functions here (one collocation interval's rows and Jacobian; the summary's point functions).  These do
not depend on the mesh — they are mapped over the intervals or points by CasADi — so one compilation serves
every mesh, refinement and parameter value; three small graphs of one mesh (the isotropic summary's first
pass, the packing onto the half mesh, Newton's residual) are compiled whole, once per mesh (:func:`whole`).
Libraries are kept on disk:

* the key is a SHA-256 of the function's serialisation, CasADi's version, the compiler flags and the
  platform (OS and machine: a cache directory shared by the nodes of a cluster may hold libraries of
  several), not the compiler (a library any compiler built does the same operations);
* a library that does not load (damaged, or not a library) is compiled again once, in place;
* the library lies in :func:`cache_directory` (``$GRANMODEL_CACHE_DIR``, else ``$XDG_CACHE_HOME/granmodel``,
  else ``~/.cache/granmodel``), under ``native/<key>.so``; it is written to a temporary name and moved into
  place, so that a process never loads a half-written library and two processes compiling the same
  function at once both succeed;
* only SX functions up to :data:`MAX_INSTRUCTIONS` instructions, and MX functions whose generated C is at
  most :data:`MAX_MX_SOURCE_BYTES` (:func:`eligible`; checked on the generated file before the compiler runs,
  because gcc's time grows faster than the code: an MX base state of an earlier build kept it busy for
  minutes with 4 GB); a larger MX function runs in the VM in every mode and leaves a marker in the cache;
* ``-ffp-contract=off``: no fused multiply–adds, so the compiled code does the VM's operations in the VM's
  order (tests/test_native.py: residuals, Jacobians and summaries agree with the VM to round-off).

The mode (:func:`mode`, :func:`use`): ``"auto"`` (default) uses a cached library or compiles where a C
compiler is found (``$CC``, else ``cc``, else ``gcc``), runs in the VM without one, and falls back to the
VM with one warning per function if compiling or loading fails; ``"always"`` raises
:class:`NativeCodeError` instead; ``"never"`` uses the VM only.  The mode changes how fast a result comes;
the result only at round-off: a compiled function gives exactly the VM's values of the same function, but
in the VM the intervals' rows are one graph with the mesh folded in as constants, which CasADi simplifies
(anisotropic residual entries differ by up to 4e-14 relative).  It is read from ``$GRANMODEL_NATIVE_CODE``
at import and set in code with :func:`use`, which also sets the variable, so that worker processes started
afterwards (a process pool's) use the same mode; a Dask cluster's workers use their own environment's.
"""
from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import warnings
import weakref
from pathlib import Path

import casadi as ca

MODES = ("auto", "always", "never")
FLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")
MAX_INSTRUCTIONS = 60_000  # larger SX functions stay in the VM: gcc's time grows faster than their size
MAX_MX_SOURCE_BYTES = 200_000  # MX functions whose generated C is larger stay in the VM (module docstring)
COMPILE_TIMEOUT_S = 900


class NativeCodeError(RuntimeError):
    """A function could not be compiled in mode 'always' (the compiler's message is in the text)."""


def _mode_from_environment() -> str:
    value = os.environ.get("GRANMODEL_NATIVE_CODE", "auto").strip().lower()
    if value not in MODES:
        raise ValueError(f"GRANMODEL_NATIVE_CODE must be one of {', '.join(MODES)}, got {value!r}")
    return value


_state = {"mode": _mode_from_environment()}
_loaded: dict = {}  # key -> the loaded Function, the function itself (its C too large), or why it failed
_lock = threading.Lock()
_building: dict = {}  # key -> the lock of the thread loading or compiling it (compiled)
_keys = weakref.WeakKeyDictionary()  # function -> its key: each function object serialised once (compiled)


def mode() -> str:
    """The current mode: 'auto', 'always' or 'never' (module docstring)."""
    return _state["mode"]


class _Restore:
    """What :func:`use` returns: on leaving a ``with`` block, the mode before the call is set again."""

    def __init__(self, previous: str):
        self.previous = previous

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        _set(self.previous)
        return False


def _set(new_mode: str) -> None:
    _state["mode"] = new_mode
    os.environ["GRANMODEL_NATIVE_CODE"] = new_mode  # worker processes started from here use it too


def use(new_mode: str) -> _Restore:
    """Set the mode for the whole process (and the worker processes it starts: the environment variable is
    set too), now: ``native.use("never")``; as ``with native.use("never"):`` the previous mode is set again on
    leaving the block.  The mode is process-wide, not per thread: a block in one thread changes what the
    others' next evaluations use (to round-off the same values, module docstring)."""
    if new_mode not in MODES:
        raise ValueError(f"native code mode must be one of {', '.join(MODES)}, got {new_mode!r}")
    restore = _Restore(_state["mode"])
    _set(new_mode)
    return restore


def compiler() -> list | None:
    """The C compiler command: ``$CC`` (split as a shell would: ``ccache gcc`` works), else ``cc``, else
    ``gcc`` on the PATH; None if there is none."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        return shlex.split(cc)
    found = shutil.which("cc") or shutil.which("gcc")
    return None if found is None else [found]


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


def _build(function: ca.Function, cc: list, library: Path) -> None:
    """Generate C for ``function`` and compile it into ``library`` (atomically: temporary name, then move).
    An MX function whose C exceeds :data:`MAX_MX_SOURCE_BYTES` is not compiled: :class:`_TooLarge`, and a marker
    ``<key>.too-large-<limit>`` beside the libraries, so that no process generates its code again under that limit."""
    library.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=library.parent, prefix=".build-") as work:
        name = f"{function.name()}_{library.stem}"
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        generator.add(function)
        generator.generate(work + os.sep)
        source = Path(work) / f"{name}.c"
        size = source.stat().st_size
        if function.is_a("MXFunction") and size > MAX_MX_SOURCE_BYTES:
            try:
                _too_large(library).touch()
            except OSError:  # a cache that cannot be written: the next process generates it again, that is all
                pass
            raise _TooLarge(f"{size} bytes of C > {MAX_MX_SOURCE_BYTES}")
        target = Path(work) / f"{name}.so"
        run = subprocess.run([*cc, *FLAGS, str(source), "-o", str(target), "-lm"],
                             capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
        if run.returncode == -signal.SIGINT:  # Ctrl-C reached the compiler (a prefetch thread's): not its failure
            raise KeyboardInterrupt(f"{' '.join(cc)} interrupted on {function.name()}")
        if run.returncode != 0:
            raise NativeCodeError(f"{' '.join(cc)} failed on {function.name()} (exit {run.returncode}): "
                                  f"{run.stderr.strip()[-2000:]}")
        os.replace(target, library)


def _too_large(library: Path) -> Path:
    """The marker of a function whose C exceeded the current limit (a larger limit does not read it)."""
    return library.with_suffix(f".too-large-{MAX_MX_SOURCE_BYTES}")


def eligible(function: ca.Function) -> bool:
    """Whether ``function`` may be compiled at all: an SX function of at most :data:`MAX_INSTRUCTIONS`
    instructions, or an MX function (whose generated C is then checked against :data:`MAX_MX_SOURCE_BYTES`
    before it is compiled, :func:`_build`)."""
    if function.is_a("SXFunction"):
        return function.n_instructions() <= MAX_INSTRUCTIONS
    return function.is_a("MXFunction")


def compiled(function: ca.Function, current: str | None = None) -> ca.Function:
    """``function`` as native code where the mode allows and it is :func:`eligible` (else ``function``
    itself, also in mode 'always'): the same inputs and outputs, loaded from the disk cache or compiled into
    it on first use.  Thread-safe: one thread loads or compiles a given function while others wait for it;
    different functions compile at the same time (:func:`prefetch`)."""
    current = mode() if current is None else current
    if current == "never" or not eligible(function):
        return function
    with _lock:
        k = _keys.get(function)
    if k is None:  # serialising a function for its key costs ms: once per function object
        k = key(function)
        with _lock:
            _keys[function] = k
    with _lock:
        if k not in _loaded:
            building = _building.setdefault(k, threading.Lock())
    warning = None
    if k not in _loaded:
        with building:  # the compiler runs outside _lock: other functions load and compile meanwhile
            if k not in _loaded:
                _loaded[k], warning = _load_or_reason(function, k, current)  # recorded before any warning
            with _lock:
                _building.pop(k, None)
    if warning is not None:  # once: by the call that tried
        warnings.warn(warning, RuntimeWarning, stacklevel=2)
    loaded = _loaded[k]
    if isinstance(loaded, str):  # failed in this process
        if current == "always":
            raise NativeCodeError(loaded)
        return function
    return loaded


def _load_or_reason(function: ca.Function, k: str, current: str) -> tuple:
    """(the loaded library of ``function`` (key ``k``), ``function`` itself where its C is too large, or the text of
    why it failed; the warning to give, or None: in mode 'auto' a failure is warned of, unless there is no
    compiler at all).  A compiler stopped by Ctrl-C is not a failure: KeyboardInterrupt, nothing recorded."""
    try:
        return _load(function, cache_directory() / "native" / f"{k}.so"), None
    except (OSError, RuntimeError, subprocess.SubprocessError) as err:
        if isinstance(err, _TooLarge):  # by design in the VM, in every mode
            return function, None
        message = f"native code for {function.name()}: {err}"
        if current != "always" and not isinstance(err, _NoCompiler):  # no compiler: the documented VM case
            return message, f"granmodel: {function.name()} runs in CasADi's virtual machine: {message}"
        return message, None


def prefetch(functions, current: str | None = None) -> None:
    """Load or compile ``functions`` at the same time, one thread each, so that the :func:`compiled` calls that
    follow find them loaded: for the functions one build needs together (a mesh's residual and Jacobian pieces,
    a summary's first pass and its peak), whose first compilations then take the longest one's time rather
    than the sum on a machine with the cores for them.  The compiler runs as a subprocess, so the threads
    wait in parallel.  A failure is recorded as :func:`compiled` records it (its warning given here) and, in
    mode 'always', raised by the call that needs the function.  On Ctrl-C the calls not yet started are
    cancelled and the interrupt is raised at once; compilations already running finish in their threads."""
    current = mode() if current is None else current
    todo = [f for f in functions if current != "never" and eligible(f)]
    if len(todo) < 2:
        return
    from concurrent.futures import ThreadPoolExecutor

    def one(function):
        try:
            compiled(function, current)
        except NativeCodeError:  # mode 'always': raised again where the function is needed
            pass

    pool = ThreadPoolExecutor(max_workers=len(todo))
    try:
        list(pool.map(one, todo))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def whole(build, current: str, graph: ca.Function | None = None) -> ca.Function:
    """The MX function ``build(mode)`` as one piece of native code where mode ``current`` allows and its C is small
    enough (:func:`compiled`, :data:`MAX_MX_SOURCE_BYTES`): built on its sub-functions' VM forms (``build("never")``,
    or ``graph`` if the caller has built it), which the code generator writes into the same C file, so that the
    MX graph's own operations (products with the interpolation matrices, sums, indexing) run compiled too; else
    ``build(current)``, the graph in CasADi's VM calling each sub-function's own native code.  A graph that holds
    a mesh is compiled once per mesh (the isotropic summary's first pass and packing: 108 → 70 µs a first pass
    on 32×5)."""
    if current != "never":
        graph = build("never") if graph is None else graph
        found = compiled(graph, current)
        if found is not graph:
            return found
    return build(current)


class PerMode:
    """A value built once per mode by ``build(mode)`` — e.g. an MX function calling :func:`compiled` functions,
    which differ between the modes — and returned for the current mode by calling this."""

    def __init__(self, build):
        self._build, self._built = build, {}

    def __getstate__(self) -> dict:  # copies and pickles carry the recipe, not the built (loaded) functions
        return {"build": self._build}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["build"])

    def __call__(self):
        current = mode()
        found = self._built.get(current)
        if found is None:
            found = self._built[current] = self._build(current)
        return found


class _NoCompiler(NativeCodeError):
    """No C compiler found (and no library in the cache)."""


class _TooLarge(NativeCodeError):
    """An MX function whose generated C is too large to compile quickly: it runs in the VM, in every mode."""


def _load(function: ca.Function, library: Path) -> ca.Function:
    """The library of ``function`` loaded: from the cache if it is there and loads (no compiler needed), else
    compiled (again, in place) first.  A library compiled here that does not load is deleted, so that the
    next process does not load it again."""
    if library.exists():
        try:
            return ca.external(function.name(), str(library))
        except RuntimeError:
            pass  # damaged: compiled again below
    if _too_large(library).exists():
        raise _TooLarge("its generated C was too large (marker in the cache)")
    cc = compiler()
    if cc is None:
        raise _NoCompiler("no C compiler found ($CC, cc, gcc)")
    _build(function, cc, library)
    try:
        return ca.external(function.name(), str(library))
    except RuntimeError:
        library.unlink(missing_ok=True)
        raise
