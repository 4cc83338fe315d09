"""Plugin registries read from Python entry points (built-ins register the same way).

Groups: ``granmodel.models``, ``granmodel.closures``, ``granmodel.boundaries``,
``granmodel.radial_distributions``.  Lookups are lazy; an unknown name raises
:class:`UnknownPluginError` listing what is registered.
"""
from __future__ import annotations

from collections.abc import Mapping
from importlib.metadata import entry_points

from granmodel.errors import UnknownPluginError

__all__ = ["Registry", "UnknownPluginError", "boundaries", "closures", "model_name", "models",
           "radial_distributions"]


class Registry(Mapping):
    """Mapping name → plugin class for one entry-point group."""

    def __init__(self, group: str, what: str):
        self.group, self.what = group, what
        self._loaded: dict[str, type] = {}
        self._runtime: set[str] = set()

    def _points(self):
        return {ep.name: ep for ep in entry_points(group=self.group)}

    def __getitem__(self, name: str) -> type:
        if name not in self._loaded:
            points = self._points()
            if name not in points:
                raise UnknownPluginError(
                    f"unknown {self.what} '{name}'; registered: {', '.join(sorted(points)) or 'none'}"
                )
            self._loaded[name] = points[name].load()
        return self._loaded[name]

    def register(self, name: str, cls: type) -> None:
        """Register ``cls`` under ``name`` at run time (a plugin not installed as a package, e.g. in a
        notebook or a test); an installed entry point of the same name is shadowed."""
        self._loaded[name] = cls
        self._runtime.add(name)

    def unregister(self, name: str) -> None:
        """Remove a run-time registration (installed entry points stay)."""
        self._loaded.pop(name, None)
        self._runtime.discard(name)

    def __iter__(self):
        return iter(sorted(set(self._points()) | self._runtime))

    def __len__(self) -> int:
        return len(list(iter(self)))

    def describe(self) -> dict[str, str]:
        """name → first line of the plugin's docstring, and where it comes from."""
        out, points = {}, self._points()
        for name in self:
            doc = (self[name].__doc__ or "").strip().splitlines()
            where = points[name].value if name in points and name not in self._runtime \
                else "registered at run time"
            out[name] = f"{doc[0] if doc else ''}  [{where}]"
        return out


models = Registry("granmodel.models", "model")
closures = Registry("granmodel.closures", "closure")
boundaries = Registry("granmodel.boundaries", "boundary kind")
radial_distributions = Registry("granmodel.radial_distributions", "radial distribution")


def model_name(problem) -> str:
    """The model a problem runs: ``problem.model`` if set, else its closure's ``default_model``."""
    if getattr(problem, "model", None):
        return problem.model
    return closures[problem.closure.name].default_model
