"""Issue 14: grid maps on a local process pool and on Dask give the serial results, bit for bit, in order;
an interrupted map keeps the rows it finished."""
from __future__ import annotations

import numpy as np
import pytest

import granmodel.studies.sweep as sweep_module
from granmodel import Problem, grid_sweep
from granmodel.errors import InputError
from tests.conftest import FIG51

AXES = {"vibration.theta_deg": [0.0, 40.0, 80.0], "vibration.phase_nt_deg": [0.0, 60.0, 120.0]}


@pytest.fixture(scope="module")
def serial():
    return grid_sweep(Problem.model_validate(FIG51), AXES, progress=False)


def _same(a, b):
    assert a.shape == b.shape and a.statuses == b.statuses and a.complete and b.complete
    for key in ("T_sqrt_base", "nu_base", "beta", "u_t", "mass_flow_t"):
        np.testing.assert_array_equal(a.array(key), b.array(key), err_msg=key)
    assert [s.solver.iterations for s in a.solutions] == [s.solver.iterations for s in b.solutions]


def test_the_driven_grid_is_not_trivial(serial):
    u = serial.array("u_t")
    assert np.ptp(serial.array("T_sqrt_base")) > 1.0 and np.abs(u).max() > 0.1  # θ and ξ_nt both matter


def test_a_process_pool_gives_the_serial_results(serial):
    _same(serial, grid_sweep(Problem.model_validate(FIG51), AXES, progress=False, workers=2))


def test_a_row_that_changes_mesh_gives_the_serial_results_on_a_pool():
    """A row whose start was refined (12 -> 64 intervals) and whose next points coarsen (40, 32): the worker
    interpolates the detached start onto the new mesh through an evaluator rebuilt from its problem and
    unknowns.  Before, the worker's rows failed ('a ... bed has no field to evaluate') where the serial run
    converged."""
    problem = Problem.model_validate({
        "closure": "anisotropic", "particles": {"restitution": 0.9}, "bed": {"mass_holdup": 5},
        "boundary": {"kind": "square", "spacing_t": 0.22, "size_ratio": 1, "restitution": 0.9},
        "vibration": {"energy": 4, "theta_deg": 54.74, "phi_deg": 0, "phase_nt_deg": 0},
        "solver": {"mesh_intervals": 12}})
    axes = {"vibration.theta_deg": [54.74], "vibration.phase_nt_deg": [0.0, 20.0, 40.0]}
    serial_row = grid_sweep(problem, axes, progress=False)
    assert [s.solver.mesh_intervals for s in serial_row.solutions] == [64, 40, 32]  # the case meant
    _same(serial_row, grid_sweep(problem, axes, progress=False, workers=2))


def test_dask_local_cluster_gives_the_serial_results(serial):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        _same(serial, grid_sweep(Problem.model_validate(FIG51), AXES, progress=False, executor=client))


def test_an_interrupted_map_keeps_the_rows_it_finished(monkeypatch, tmp_path):
    real, calls = sweep_module.solve_row, []

    def interrupting(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "solve_row", interrupting)
    grid = grid_sweep(Problem.model_validate(FIG51), AXES, progress=False)
    assert grid.interrupted and not grid.complete and len(grid.solutions) == 3  # the first row only
    assert "interrupted after 3 of 9 points" in grid.stopped
    assert np.isnan(grid.array("beta")[1:]).all() and np.isfinite(grid.array("beta")[0]).all()
    grid.to_json(tmp_path / "g.json")
    assert sweep_module.GridResult.from_json(tmp_path / "g.json").statuses == grid.statuses


def test_workers_must_be_a_positive_whole_number():
    with pytest.raises(InputError, match="workers"):
        grid_sweep(Problem.model_validate(FIG51), AXES, progress=False, workers=0)


def test_figures_on_a_process_pool_write_what_a_serial_run_writes(tmp_path):
    """granmodel figures --workers: the figure jobs on a pool give the serial run's JSON tables."""
    import json

    from granmodel.figures import figure_jobs, make_figures

    only = ["2.1", "2.2", "5.6"]  # 5.6 shares its sweep with 5.5 and 5.7: their group is one job
    assert ("5.5", "5.6", "5.7") in figure_jobs()
    make_figures(tmp_path / "serial", only=only, progress=False)
    make_figures(tmp_path / "pool", only=only, progress=False, workers=2)
    serial = sorted(p.name for p in (tmp_path / "serial").iterdir())
    assert serial == sorted(p.name for p in (tmp_path / "pool").iterdir()) and len(serial) >= 6
    for name in serial:
        if name.endswith(".json"):
            assert json.loads((tmp_path / "serial" / name).read_text()) == json.loads((tmp_path / "pool" / name).read_text())
