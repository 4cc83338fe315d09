"""Atomic, strict output: every file granmodel writes goes through here.

* :func:`atomic_write_bytes` / :func:`atomic_write_text`: the content is built in memory, written to a
  temporary file in the target's directory, flushed and fsync'ed, then ``os.replace``'d onto the
  target.  An interrupt (Ctrl-C) or a failure at any point leaves the old file as it was and removes
  the temporary file; failures are raised as :class:`~granmodel.errors.OutputError`.  Ctrl-C during
  a write is held back until the write has finished (or been undone) and then raised.
* :func:`atomic_write_json`: strict JSON (``allow_nan=False``): non-finite numbers (NaN, ±inf) are
  written as ``null`` and the written data says where (a ``non_finite`` entry, see :func:`annotate`).
* :func:`atomic_savefig`: a matplotlib figure, the same way.
"""
from __future__ import annotations

import json
import math
import os
import signal
import tempfile
import threading
from pathlib import Path

import numpy as np

from granmodel.errors import OutputError

NON_FINITE_NOTE = "non-finite numbers (NaN, ±inf) are written as null"


#: The format tag of every JSON file granmodel writes (``"format"``); bumped when a shape changes.
FORMAT = "granmodel-result/1"


def envelope(kind: str, payload: dict) -> dict:
    """The one shape of granmodel's JSON outputs: ``format``, ``kind`` (solution, sweep, grid, relaxation,
    shear, validation, …) and the granmodel version that wrote it, then the payload."""
    from granmodel.version import __version__

    return {"format": FORMAT, "kind": kind, "granmodel_version": __version__, **payload}


def read_result(path, kind: str | None = None) -> dict:
    """A JSON file written by granmodel (:func:`envelope`), checked for its format and, if given, kind;
    :class:`~granmodel.errors.InputError` naming the file otherwise."""
    from granmodel.errors import InputError

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a granmodel JSON result ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{path}: not a granmodel result of format {FORMAT} (format: {found!r})")
    if kind is not None and data.get("kind") != kind:
        raise InputError(f"{path}: a granmodel '{data.get('kind')}' result, expected '{kind}'")
    return data


# --- strict JSON values ---------------------------------------------------------------------------
def strict(obj, where: str = ""):
    """``obj`` as plain JSON values (numpy scalars and arrays converted, tuples as lists) with every
    non-finite float replaced by None; returns ``(value, paths)`` where ``paths`` lists the dotted
    locations of the replaced numbers (list indices as ``[i]``)."""
    paths: list = []
    return _strict(obj, where, paths), paths


def _strict(obj, where, paths):
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if math.isfinite(value):
            return value
        paths.append(where or "(value)")
        return None
    if isinstance(obj, np.ndarray):
        return _strict(obj.tolist(), where, paths)
    if isinstance(obj, dict):
        return {str(k): _strict(v, f"{where}.{k}" if where else str(k), paths) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v, f"{where}[{i}]", paths) for i, v in enumerate(obj)]
    if isinstance(obj, Path):
        return str(obj)
    raise OutputError(f"cannot write {type(obj).__name__} at '{where or '(top)'}' as JSON")


def collapse(paths) -> list:
    """Distinct locations with list indices dropped ('profiles.nu[3]' -> 'profiles.nu'), in order."""
    out = []
    for p in paths:
        key = p.split("[", 1)[0] if "[" in p else p
        if key and key not in out:
            out.append(key)
    return out


def annotate(data, paths):
    """Say in ``data`` where non-finite numbers became null: a dict gets a top-level ``non_finite``
    entry (note and locations); a list of dicts gets one per affected element."""
    if not paths:
        return data
    if isinstance(data, dict):
        if "non_finite" not in data:
            data["non_finite"] = {"note": NON_FINITE_NOTE, "where": collapse(paths)}
        return data
    if isinstance(data, list):
        for i, item in enumerate(data):
            mine = [p[len(f"[{i}]"):].lstrip(".") for p in paths if p.startswith(f"[{i}]")]
            if mine and isinstance(item, dict) and "non_finite" not in item:
                item["non_finite"] = {"note": NON_FINITE_NOTE, "where": collapse(mine)}
    return data


def dumps_strict(data, indent: int | None = 1) -> str:
    """Strict JSON text of ``data`` (non-finite numbers as null, annotated as in :func:`annotate`)."""
    clean, paths = strict(data)
    clean = annotate(clean, paths)
    try:
        return json.dumps(clean, indent=indent, allow_nan=False)
    except (TypeError, ValueError) as exc:  # unreachable after strict(); kept as a guard
        raise OutputError(f"result is not strict JSON: {exc}") from exc


# --- atomic files ---------------------------------------------------------------------------------
def _write(fh, data: bytes) -> None:
    """Write ``data`` to the open temporary file (one place, so tests can make it fail part-way)."""
    fh.write(data)


def _mode_for(target: Path) -> int:
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror + (f": {exc.filename}" if exc.filename else "")
    return str(exc) or type(exc).__name__


class _DeferredInterrupt:
    """Hold back Ctrl-C (SIGINT) while a write and its clean-up run, then hand it to the handler
    that was installed (Python's raises KeyboardInterrupt): no interrupt can fall between creating
    the temporary file and removing or renaming it.  Only in the main thread and when a Python
    handler is installed; otherwise a no-op."""

    def __enter__(self):
        self.received, self.previous = False, None
        if threading.current_thread() is threading.main_thread() and callable(signal.getsignal(signal.SIGINT)):
            self.previous = signal.signal(signal.SIGINT, self._hold)
        return self

    def _hold(self, signum, frame):
        self.received = True

    def __exit__(self, *exc_info):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            if self.received:
                self.previous(signal.SIGINT, None)
        return False


def _atomic(path, writer) -> Path:
    """Run ``writer(binary file)`` on a temporary file next to ``path`` and move it into place
    (Ctrl-C held back until the target is complete or untouched and the temporary file gone)."""
    with _DeferredInterrupt():
        return _atomic_now(path, writer)


def _atomic_now(path, writer) -> Path:
    target = Path(path)
    if target.is_dir():
        raise OutputError(f"cannot write {target}: it is a directory")
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: folder {folder}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(target))
        os.replace(tmp, target)
        tmp = None
    except OutputError:
        raise
    except Exception as exc:
        raise OutputError(f"cannot write {target}: {_describe(exc)} (an existing file there is unchanged)") from exc
    finally:  # also on KeyboardInterrupt, which propagates
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
    try:  # make the rename durable; best effort (not every platform can open a directory)
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
    return target


def atomic_write_bytes(path, data: bytes) -> Path:
    """Replace ``path`` by ``data`` atomically (see the module note); returns the path."""
    return _atomic(path, lambda fh: _write(fh, data))


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    """Replace ``path`` by ``text`` atomically."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_netcdf(path, dataset) -> Path:
    """An :class:`xarray.Dataset` as NetCDF 3 (through scipy: no netCDF4 library needed), atomically."""
    return atomic_write_bytes(path, bytes(dataset.to_netcdf(engine="scipy")))


def atomic_write_json(path, data, indent: int | None = 1) -> Path:
    """Replace ``path`` by strict JSON of ``data`` (non-finite numbers as null, annotated)."""
    return atomic_write_text(path, dumps_strict(data, indent) + "\n")


def atomic_savefig(fig, path, **kwargs) -> Path:
    """``fig.savefig`` into ``path`` atomically (format from the suffix unless given)."""
    target = Path(path)
    kwargs.setdefault("format", target.suffix.lstrip(".").lower() or None)
    if kwargs["format"] is None:
        del kwargs["format"]
    return _atomic(target, lambda fh: fig.savefig(fh, **kwargs))


def loads_strict(text: str):
    """Parse JSON rejecting NaN / Infinity (what a standard strict parser does)."""
    def reject(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=reject)
