"""Named layouts: the one place where named things (states, parameters, residual rows) become positions.

A :class:`NamedLayout` is an ordered list of named blocks, each of a fixed size.  Everything
outside this module addresses a vector through it by name::

    layout = NamedLayout([("m_t", 1), ("beta", 6), ("weights", n)])
    v = layout.pack(m_t=5.0, beta=b6, weights=w)       # numpy vector
    layout.unpack(p)["beta"]                            # CasADi slice, numpy slice or column block
    layout.replace(v, m_t=2.5)                          # copy with one block changed

``unpack`` works on CasADi column vectors (SX/MX/DM: blocks of size 1 come back as scalars)
and on numpy arrays, whose *last* axis is the layout (so a profile of states, shape
(n_points, size), unpacks to per-point arrays).

Symmetric 3×3 tensors are stored in one component order everywhere in granmodel:
the diagonal, then the upper off-diagonal entries row by row — (11, 22, 33, 12, 13, 23),
:data:`SYMMETRIC_PAIRS` — and symmetric 2×2 ones as (11, 22, 12).  A traceless tensor
drops the 11 entry (:data:`DEVIATORIC_PAIRS`).
"""
from __future__ import annotations

from collections.abc import Iterable

import casadi as ca
import numpy as np

SYMMETRIC_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
DEVIATORIC_PAIRS = SYMMETRIC_PAIRS[1:]  # K̂_11 = −K̂_22 − K̂_33
SYMMETRIC_PAIRS_2D = ((0, 0), (1, 1), (0, 1))


class NamedLayout:
    """Ordered named blocks of a flat vector."""

    def __init__(self, blocks: Iterable[tuple[str, int]]):
        self.blocks = tuple((str(name), int(size)) for name, size in blocks)
        names = [name for name, _ in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate names in layout: {names}")
        self._slices, start = {}, 0
        for name, size in self.blocks:
            if size < 0:
                raise ValueError(f"block '{name}' has negative size {size}")
            self._slices[name] = slice(start, start + size)
            start += size
        self.size = start
        self._symbolic = None  # (symbol, its blocks): the last symbolic vector unpacked

    @property
    def names(self) -> tuple[str, ...]:
        """The block names, in order."""
        return tuple(name for name, _ in self.blocks)

    def __contains__(self, name: str) -> bool:
        return name in self._slices

    def __repr__(self) -> str:
        return "NamedLayout(" + ", ".join(f"{n}[{s}]" for n, s in self.blocks) + ")"

    def slice(self, name: str) -> slice:
        """The positions of block ``name``; KeyError naming the layout for an unknown block."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no block '{name}' in {self!r}") from None

    def sizeof(self, name: str) -> int:
        """The number of entries of block ``name``."""
        s = self.slice(name)
        return s.stop - s.start

    def extended(self, blocks: Iterable[tuple[str, int]]) -> "NamedLayout":
        """This layout followed by more blocks."""
        return NamedLayout(self.blocks + tuple(blocks))

    # --- reading ------------------------------------------------------------------------------
    def unpack(self, v) -> dict:
        """name → block of ``v`` (CasADi: scalars for size-1 blocks; numpy: along the last axis)."""
        if isinstance(v, (ca.SX, ca.MX, ca.DM)):
            if v.shape[0] != self.size:
                raise ValueError(f"vector of {v.shape[0]} entries for a layout of {self.size}")
            if isinstance(v, (ca.SX, ca.MX)) and self._symbolic is not None and self._symbolic[0] is v:
                return dict(self._symbolic[1])  # a build unpacks the same symbol at every collocation point
            out = {name: (v[s.start] if s.stop - s.start == 1 else v[s]) for name, s in self._slices.items()}
            if isinstance(v, (ca.SX, ca.MX)):
                self._symbolic = (v, out)
            return dict(out)
        v = np.asarray(v)
        if v.shape[-1] != self.size:
            raise ValueError(f"array with last axis {v.shape[-1]} for a layout of {self.size}")
        return {name: (v[..., s.start] if s.stop - s.start == 1 else v[..., s]) for name, s in self._slices.items()}

    def get(self, v, name: str):
        """Block ``name`` of ``v`` (``unpack(v)[name]``)."""
        return self.unpack(v)[name]

    # --- writing ------------------------------------------------------------------------------
    def pack(self, **values) -> np.ndarray:
        """Flat numpy vector from every block by name (a numpy array per block, or a scalar)."""
        if len(values) != len(self._slices) or not all(n in values for n in self._slices):
            missing = [n for n in self.names if n not in values]
            extra = [n for n in values if n not in self._slices]
            raise KeyError(f"layout {self!r}: missing {missing}, unknown {extra}")
        out = np.empty(self.size)
        for name, s in self._slices.items():
            value = values[name]
            if type(value) is float:  # a size-1 block given as a number (most of a parameter vector's blocks)
                if s.stop - s.start != 1:
                    raise ValueError(f"block '{name}' needs {s.stop - s.start} values, got 1")
                out[s.start] = value
                continue
            block = value if type(value) is np.ndarray and value.ndim == 1 else np.asarray(value, float).ravel()
            if block.size != s.stop - s.start:
                raise ValueError(f"block '{name}' needs {s.stop - s.start} values, got {block.size}")
            out[s] = block
        return out

    def replace(self, v, **values) -> np.ndarray:
        """A numpy copy of ``v`` with the named blocks replaced."""
        out = np.array(v, float).ravel().copy()
        for name, value in values.items():
            s = self.slice(name)
            out[s] = np.asarray(value, float).ravel()
        return out

    def stack(self, **values) -> np.ndarray:
        """Array (n, size) from per-point blocks: (n,) for size-1 blocks, (n, size) for the others."""
        n = None
        for value in values.values():
            value = np.asarray(value)
            if value.ndim:
                n = value.shape[0]
                break
        out = np.empty((1 if n is None else n, self.size))
        missing = [name for name in self.names if name not in values]
        if missing:
            raise KeyError(f"layout {self!r}: missing {missing}")
        for name, s in self._slices.items():
            out[:, s] = np.asarray(values[name], float).reshape(out.shape[0], s.stop - s.start)
        return out


def symmetric_from_pairs(v6):
    """3×3 symmetric matrix (CasADi) from its components in :data:`SYMMETRIC_PAIRS` order."""
    rows = [[None] * 3 for _ in range(3)]
    for a, (i, j) in enumerate(SYMMETRIC_PAIRS):
        rows[i][j] = rows[j][i] = v6[a]
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def pairs_of(A) -> list:
    """Components of a symmetric 3×3 (numpy, object array or CasADi) in :data:`SYMMETRIC_PAIRS` order."""
    return [A[i, j] for i, j in SYMMETRIC_PAIRS]


def deviator_from_pairs(d22, d33, d12, d13, d23):
    """Traceless symmetric 3×3 (numpy object array) from (22, 33, 12, 13, 23); 11 = −22 − 33."""
    return np.array([[-d22 - d33, d12, d13], [d12, d22, d23], [d13, d23, d33]], dtype=object)


def trace_and_deviator(A) -> list:
    """[tr A, Â_22, Â_33, A_12, A_13, A_23] of a symmetric 3×3: the trace, then the deviator in
    :data:`DEVIATORIC_PAIRS` order."""
    tr = A[0, 0] + A[1, 1] + A[2, 2]
    return [tr, A[1, 1] - tr / 3.0, A[2, 2] - tr / 3.0, A[0, 1], A[0, 2], A[1, 2]]


def symmetric_2d_from_pairs(v3):
    """2×2 symmetric matrix (CasADi) from (11, 22, 12)."""
    return ca.vertcat(ca.horzcat(v3[0], v3[2]), ca.horzcat(v3[2], v3[1]))
