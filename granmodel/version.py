"""The installed granmodel version (from the package metadata; pyproject.toml is its one source)."""
from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("granmodel")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
