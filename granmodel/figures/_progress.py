"""Progress of the figure modules: one INFO record per figure (which, what it wrote, how long)."""
from __future__ import annotations

import logging
import time
from contextlib import contextmanager


@contextmanager
def made(logger: logging.Logger, label: str):
    """Time one figure; the body appends the files it wrote to the yielded list.  On leaving:
    INFO "Fig 5.1: wrote fig5_1.png, fig5_1.json (2.3 s)" (nothing if no file was written)."""
    start = time.perf_counter()
    written: list = []
    yield written
    if written:
        logger.info("%s: wrote %s (%.1f s)", label, ", ".join(str(p) for p in written), time.perf_counter() - start)
