"""The cache of compiled discretisations: an explicit object, shared on purpose.

Building a model's collocation problem (CasADi graph, exact sparse Jacobian) costs 0.3–2 s; every
input that is only a number (θ, E, m_t, e, e_w, spacings, r, …) is a CasADi parameter, so problems
that differ only in numbers share one build.  A build holds no solver state (Newton's factors
belong to :class:`granmodel.solvers.newton.NewtonSolver`), so sharing it cannot couple two runs.
"""
from __future__ import annotations

from collections import OrderedDict

from granmodel import registry
from granmodel.discretisation.collocation import CollocationProblem


class CompiledCache:
    """Least-recently-used store of (model, CollocationProblem) by structure."""

    def __init__(self, max_size: int = 48):
        self.max_size = max_size
        self._store: OrderedDict = OrderedDict()
        self._models: OrderedDict = OrderedDict()  # one model instance per structure, shared by its meshes
        self.builds = 0

    def __len__(self) -> int:
        return len(self._store)

    def clear(self) -> None:
        """Drop every stored build and model (the next ``get`` of each structure builds again)."""
        self._store.clear()
        self._models.clear()

    @staticmethod
    def _remember(store: OrderedDict, key, value, max_size: int) -> None:
        store[key] = value
        if len(store) > max_size:
            store.popitem(last=False)

    def get(self, model_cls, problem, n_nodes: int, n_intervals: int | None = None):
        """The model instance and compiled problem for ``problem``'s structure (built on first use).  The
        model instance is one per structure, shared by the builds on every mesh of it (a refinement, the
        error estimate's half mesh, a sweep's coarsening), so that the model's own CasADi functions (local
        formulas, summaries, the pieces of the collocation rows) are built once, not once per mesh."""
        spec, opts = problem.closure, problem.solver
        n_intervals = opts.mesh_intervals if n_intervals is None else n_intervals
        structure = model_cls.structure_of(problem)
        model_key = (model_cls.name, spec.name, spec.radial_distribution, spec.packing_limit,
                     problem.boundary.kind, n_nodes, structure)
        key = model_key + (n_intervals, opts.degree, opts.mesh_grading)
        if key in self._store:
            self._store.move_to_end(key)
            if model_key in self._models:
                self._models.move_to_end(model_key)  # a structure in use is not evicted before its builds
            return self._store[key]
        model = self._models.get(model_key)
        if model is None:
            radial = registry.radial_distributions[spec.radial_distribution](spec.packing_limit)
            closure = registry.closures[spec.name](radial)
            model = model_cls(closure, registry.boundaries[problem.boundary.kind], n_nodes, structure)
        else:
            self._models.move_to_end(model_key)
        self._remember(self._models, model_key, model, self.max_size)
        compiled = CollocationProblem(model, n_intervals, opts.degree, model.mesh(n_intervals, opts.mesh_grading))
        self.builds += 1
        self._remember(self._store, key, (model, compiled), self.max_size)
        return model, compiled


default_cache = CompiledCache()
