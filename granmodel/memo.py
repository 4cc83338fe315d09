"""Bounded memo tables: values built on first use, the most recently used few kept (thread-safe).

For what a long-lived object builds per size or per mesh (a model instance serves every mesh of its
structure, granmodel.discretisation.cache): without a bound such tables grow with every point count a run
ever asks for.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Callable

_LOCK = threading.Lock()


def recall(table: OrderedDict, key, build: Callable, keep: int, valid: Callable = lambda value: True):
    """``table[key]`` if present and ``valid``, else ``build()`` stored under ``key``; the ``keep`` most
    recently used entries are kept.  ``build`` runs outside the lock (two threads may both build; one wins)."""
    with _LOCK:
        value = table.get(key)
        if value is not None and valid(value):
            table.move_to_end(key)
            return value
    value = build()
    with _LOCK:
        table[key] = value
        table.move_to_end(key)
        while len(table) > keep:
            table.popitem(last=False)
    return value
