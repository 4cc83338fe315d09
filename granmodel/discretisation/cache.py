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
from granmodel.memo import recall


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

        def new_model():  # a build still stored keeps its model (the structure's models table evicted it)
            stored = self._store.get(key)
            if stored is not None:
                return stored[0]
            radial = registry.radial_distributions[spec.radial_distribution](spec.packing_limit)
            closure = registry.closures[spec.name](radial)
            return model_cls(closure, registry.boundaries[problem.boundary.kind], n_nodes, structure)

        model = recall(self._models, model_key, new_model, self.max_size)  # in use: kept recent with its builds

        def build():
            self.builds += 1
            return model, CollocationProblem(model, n_intervals, opts.degree, model.mesh(n_intervals, opts.mesh_grading))

        return recall(self._store, key, build, self.max_size)


default_cache = CompiledCache()
