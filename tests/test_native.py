"""Native code (granmodel.discretisation.native): the same numbers as CasADi's VM, a disk cache that a second
process loads without compiling, a clear fall-back or error without a compiler, and pickles that work.

The agreement tests need a C compiler (``cc``/``gcc``/``$CC``); without one they are skipped and say so.
"""
from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
import warnings

import casadi as ca
import numpy as np
import pytest

from granmodel import Problem, Simulation
from granmodel.discretisation import native
from granmodel.discretisation.collocation import NumericFunction
from tests.conftest import DRIVEN

needs_compiler = pytest.mark.skipif(native.compiler() is None, reason="no C compiler: native code not testable")


def _small_function(tag: float) -> ca.Function:
    x, c = ca.SX.sym("x", 3), ca.SX.sym("c")
    return ca.Function("small", [x, c], [ca.vertcat(ca.exp(x[0]) * c + tag, ca.sin(x[1]) / (1 + x[2] ** 2))])


def _relative(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@needs_compiler
@pytest.mark.parametrize("closure", ["isotropic", "anisotropic"])
def test_native_residual_and_jacobian_are_the_vms(closure):
    """R and the Jacobian at a solution and at a perturbed point: native code (the compiled interval mapped
    over the intervals) against the VM (the inlined SX graph), to round-off."""
    changes = {"solver.mesh_intervals": 12, "solver.error_estimate": False} if closure == "anisotropic" else {}
    problem = Problem.model_validate({**DRIVEN, "closure": closure})
    for path, value in changes.items():
        problem = problem.replace(path, value)
    sim = Simulation(problem)
    sol = sim.solve()
    assert sol.converged, sol.solver.message
    compiled = Simulation(sol.problem).compiled
    X = np.asarray(sol.discrete.unknowns, float)
    rng = np.random.default_rng(3)
    with native.use("always"):
        assert compiled.uses_native_code  # the comparison below is native against the VM, not the VM twice
    with native.use("never"):
        assert not compiled.uses_native_code
    for point in (X, X * (1 + 1e-3 * rng.standard_normal(X.size))):
        with native.use("never"):
            r_vm, J_vm = compiled.residual_and_jacobian(point, sim.p)
            r_alone_vm = compiled.residual_values(point, sim.p)
        with native.use("always"):
            r_nat, J_nat = compiled.residual_and_jacobian(point, sim.p)
            r_alone_nat = compiled.residual_values(point, sim.p)
        scale = max(np.max(np.abs(r_vm)), 1.0)
        assert np.max(np.abs(r_nat - r_vm)) <= 1e-13 * scale
        assert np.max(np.abs(r_alone_nat - r_alone_vm)) <= 1e-13 * scale
        assert np.array_equal(J_nat.indices, J_vm.indices) and np.array_equal(J_nat.indptr, J_vm.indptr)
        assert _relative(J_nat.data, J_vm.data) <= 1e-13


@needs_compiler
def test_native_and_vm_solves_give_the_same_summary_and_estimate():
    problem = Problem.model_validate(DRIVEN).replace("vibration.theta_deg", 30.0)
    with native.use("never"):
        vm = Simulation(problem).solve()
    with native.use("always"):
        nat = Simulation(problem).solve()
    assert vm.converged and nat.converged
    worst = {k: _relative(nat.summary[k], vm.summary[k]) for k, v in vm.summary.items() if isinstance(v, float)}
    assert max(worst.values()) <= 1e-11, worst
    assert abs(nat.solver.error_estimate - vm.solver.error_estimate) <= 1e-6 * vm.solver.error_estimate


@needs_compiler
def test_mapped_numeric_function_with_shared_inputs(tmp_path, monkeypatch):
    """map_size with shared inputs: the given-once input is the same for every point; native and VM agree."""
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    f = _small_function(0.5)
    xs = np.linspace(0.1, 1.2, 12)  # 4 points of 3
    expected = np.asarray(f.map(4)(xs.reshape(4, 3).T, 2.0)).ravel(order="F")
    for mode in ("never", "always"):
        with native.use(mode):
            got = NumericFunction(f, native=True, map_size=4, shared=(1,))(xs, 2.0)[0]
        assert _relative(got, expected) <= 1e-15, mode


@needs_compiler
def test_the_cache_holds_one_library_per_function_and_a_second_process_loads_it(tmp_path):
    """Two equal functions share one library; a new process loads it in mode 'always' with a compiler that
    would fail if called ($CC = false): the library is read from disk, not compiled again."""
    env = {**os.environ, "GRANMODEL_CACHE_DIR": str(tmp_path)}
    script = textwrap.dedent("""
        import casadi as ca, numpy as np
        from granmodel.discretisation import native
        x, c = ca.SX.sym("x", 3), ca.SX.sym("c")
        f = ca.Function("small", [x, c], [ca.vertcat(ca.exp(x[0]) * c + 0.25, ca.sin(x[1]) / (1 + x[2] ** 2))])
        g = native.compiled(f, "always")
        assert g is not f
        print(float(g([0.1, 0.2, 0.3], 2.0)[0]))
    """)
    first = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    libraries = list((tmp_path / "native").glob("*.so"))
    assert len(libraries) == 1
    second = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                            env={**env, "CC": "false"})
    assert second.returncode == 0, second.stderr
    assert second.stdout == first.stdout and float(first.stdout) == pytest.approx(np.exp(0.1) * 2 + 0.25, rel=1e-15)
    assert list((tmp_path / "native").glob("*.so")) == libraries
    assert not list((tmp_path / "native").glob(".build-*"))  # no work directory left behind
    # a compiler that fails: 'always' raises naming the function and the compiler's exit; the library stays
    broken = subprocess.run([sys.executable, "-c", script.replace("0.25", "0.75")], capture_output=True,
                            text=True, timeout=300, env={**env, "CC": "false"})
    assert broken.returncode != 0 and "NativeCodeError" in broken.stderr and "small" in broken.stderr
    assert list((tmp_path / "native").glob("*.so")) == libraries


@needs_compiler
def test_mx_functions_are_compiled_when_their_c_is_small_and_stay_in_the_vm_otherwise(tmp_path, monkeypatch):
    """An MX function (vector operations, as the ends' rows are built) compiles and gives the VM's values; one
    whose generated C exceeds MAX_MX_SOURCE_BYTES runs in the VM in every mode, without a warning, and leaves a
    marker that a second process reads instead of generating and compiling (its $CC would fail in 'always')."""
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    x, c = ca.MX.sym("x", 40), ca.MX.sym("c")
    small = ca.Function("vector_small", [x, c], [ca.sum1(ca.exp(x) * c), ca.sqrt(x + c)])
    compiled = native.compiled(small, "always")
    assert compiled is not small
    values = np.linspace(0.0, 2.0, 40)
    for got, expected in zip(NumericFunction(compiled)(values, 1.5), NumericFunction(small)(values, 1.5)):
        assert _relative(got, expected) <= 1e-15
    script = textwrap.dedent("""
        import casadi as ca
        from granmodel.discretisation import native
        x, c = ca.MX.sym("x", 40), ca.MX.sym("c")
        large = ca.Function("vector_large", [x, c], [ca.sum1(ca.exp(x) * c) + 0.5])
        in_vm = native.compiled(large, "always") is large
        print(in_vm)
    """)
    monkeypatch.setattr(native, "MAX_MX_SOURCE_BYTES", 100)  # every MX function's C is larger
    namespace = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exec(compile(script, "<large>", "exec"), namespace)  # this process: generated, found too large, marked
    assert namespace["in_vm"] and not caught
    markers = list((tmp_path / "native").glob("*.too-large-100"))
    assert len(markers) == 1 and len(list((tmp_path / "native").glob("*.so"))) == 1
    limited = "from granmodel.discretisation import native; native.MAX_MX_SOURCE_BYTES = 100\n" + script
    second = subprocess.run([sys.executable, "-c", limited], capture_output=True, text=True, timeout=300,
                            env={**os.environ, "GRANMODEL_CACHE_DIR": str(tmp_path), "CC": "false"})
    assert second.returncode == 0 and second.stdout.strip() == "True", second.stderr
    assert list((tmp_path / "native").glob("*.too-large-*")) == markers


@needs_compiler
def test_an_mx_graph_is_compiled_whole_or_else_runs_its_parts_native(tmp_path, monkeypatch):
    """native.whole: an MX graph over an SX sub-function is compiled as one piece (its sub-function generated into
    the same C), with the VM's values to the bit; where its C is too large it is the graph built for the mode —
    in the VM, calling the sub-function's own native code — and in mode 'never' the VM graph, same values."""
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    y = ca.SX.sym("y", 2)
    point = ca.Function("point_whole", [y], [ca.vertcat(ca.exp(y[0]) * y[1], ca.sqrt(y[0] * y[0] + 1.0))])
    matrix = ca.DM(np.arange(24.0).reshape(12, 2) / 7.0)
    built = []

    def build(mode, name="graph_whole"):
        X = ca.MX.sym("X", 2)
        values = native.compiled(point, mode).map(6)(ca.reshape(ca.mtimes(matrix, X), 2, 6))
        built.append(mode)
        return ca.Function(name, [X], [ca.sum2(values), values])

    x = np.array([0.3, -1.2])
    reference = NumericFunction(build("never"))(x)
    one_piece = native.whole(build, "always")
    assert built[-1] == "never" and not one_piece.is_a("MXFunction")  # the VM graph went to the compiler
    for got, expected in zip(NumericFunction(one_piece)(x), reference):
        np.testing.assert_array_equal(got, expected)
    monkeypatch.setattr(native, "MAX_MX_SOURCE_BYTES", 100)  # (a graph not compiled before in this process)
    built.clear()
    parts = native.whole(lambda mode: build(mode, "graph_too_large"), "auto")
    assert built == ["never", "auto"] and parts.is_a("MXFunction")
    for got, expected in zip(NumericFunction(parts)(x), reference):
        np.testing.assert_array_equal(got, expected)
    built.clear()
    assert native.whole(build, "never").is_a("MXFunction") and built == ["never"]


@needs_compiler
def test_cc_with_arguments(tmp_path, monkeypatch):
    """$CC is split as a shell would ('ccache gcc', 'gcc -m64')."""
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", f"{native.compiler()[0]} -g0")
    assert native.compiler()[1:] == ["-g0"]
    f = _small_function(7.5)
    assert native.compiled(f, "always") is not f


@needs_compiler
def test_a_damaged_library_is_compiled_again(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    f = _small_function(5.5)
    library = tmp_path / "native" / f"{native.key(f)}.so"
    library.parent.mkdir(parents=True)
    library.write_bytes(b"not a shared library")
    g = native.compiled(f, "always")
    assert g is not f and float(g([0.0, 0.0, 0.0], 1.0)[0]) == 6.5
    assert library.read_bytes() != b"not a shared library"  # replaced in place by the compiled one


def test_without_a_compiler_the_vm_runs_silently_and_always_raises(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # no cc, no gcc
    assert native.compiler() is None
    f = _small_function(6.5)
    assert native.compiled(f, "auto") is f  # the documented VM case: no warning (filterwarnings = error)
    with pytest.raises(native.NativeCodeError, match="no C compiler found"):
        native.compiled(f, "always")
    assert not (tmp_path / "native").exists() or not list((tmp_path / "native").glob("*.so"))


def test_a_compiler_that_does_not_run_falls_back_with_a_warning_and_always_raises(tmp_path, monkeypatch):
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    f = _small_function(1.5)
    with pytest.warns(RuntimeWarning, match="small runs in CasADi's virtual machine"):
        assert native.compiled(f, "auto") is f
    with pytest.raises(native.NativeCodeError, match="small"):
        native.compiled(_small_function(2.5), "always")
    assert native.compiled(f, "never") is f
    with native.use("auto"), pytest.warns(RuntimeWarning):  # and a NumericFunction still evaluates, in the VM
        assert float(NumericFunction(_small_function(3.5), native=True)([0.0, 0.0, 0.0], 1.0)[0][0]) == 4.5


@needs_compiler
def test_prefetch_compiles_functions_at_once_and_each_only_once(tmp_path, monkeypatch):
    """native.prefetch: the compilations of different functions overlap in time (a compiler that logs its start
    and end and takes 0.5 s: two functions' runs interleave), one function asked for by two threads at once is
    compiled once, the later compiled() calls find them loaded; a compiler failure in mode 'always' is raised by
    the compiled() call that needs the function, not by prefetch."""
    import threading

    log = tmp_path / "compiler.log"
    wrapper = tmp_path / "slow-cc"
    wrapper.write_text(textwrap.dedent(f"""\
        #!/bin/sh
        echo "start $$" >> {log}
        sleep 0.5
        {native.compiler()[0]} "$@"
        status=$?
        echo "end $$" >> {log}
        exit $status
        """))
    wrapper.chmod(0o755)
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(wrapper))
    first, second = _small_function(11.5), _small_function(12.5)
    native.prefetch([first, second], "auto")
    events = log.read_text().split()[::2]
    assert events == ["start", "start", "end", "end"], events  # both ran at the same time
    loaded = native.compiled(first, "auto")
    assert loaded is not first and float(loaded([0.0, 0.0, 0.0], 1.0)[0][0]) == 12.5
    assert len(log.read_text().splitlines()) == 4  # no third compilation

    log.unlink()
    same = _small_function(13.5)
    threads = [threading.Thread(target=native.compiled, args=(same, "auto")) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log.read_text().split()[::2] == ["start", "end"]  # three threads, one compilation

    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    broken = _small_function(14.5)
    native.prefetch([broken, _small_function(15.5)], "always")  # records the failures, raises nothing
    with pytest.raises(native.NativeCodeError, match="small"):
        native.compiled(broken, "always")


@needs_compiler
def test_a_failure_is_recorded_before_its_warning_and_an_interrupted_compiler_is_not_a_failure(tmp_path, monkeypatch):
    """With warnings as errors, the first call raises the failure's warning and the second finds the failure
    recorded (the VM, no second compilation, no second warning).  A compiler stopped by SIGINT (Ctrl-C reaching
    a prefetch thread's gcc) raises KeyboardInterrupt and records nothing: the next call compiles."""
    real = native.compiler()
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path / "cache"))
    log = tmp_path / "runs.log"
    failing = tmp_path / "failing-cc"
    failing.write_text(f"#!/bin/sh\necho run >> {log}\nexit 3\n")
    failing.chmod(0o755)
    monkeypatch.setenv("CC", str(failing))
    f = _small_function(16.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(RuntimeWarning, match="small runs in CasADi's virtual machine"):
            native.compiled(f, "auto")
        assert native.compiled(f, "auto") is f  # recorded: no warning, no second run
    assert log.read_text().split() == ["run"]

    interrupted = tmp_path / "interrupted-cc"
    interrupted.write_text("#!/bin/sh\nkill -INT $$\n")
    interrupted.chmod(0o755)
    monkeypatch.setenv("CC", str(interrupted))
    g = _small_function(17.5)
    with pytest.raises(KeyboardInterrupt):
        native.compiled(g, "always")
    monkeypatch.setenv("CC", " ".join(real))
    loaded = native.compiled(g, "always")  # nothing was recorded: compiled now
    assert loaded is not g and float(loaded([0.0, 0.0, 0.0], 1.0)[0][0]) == 18.5


def test_the_mode_is_checked_and_restored_and_reaches_worker_processes():
    before = native.mode()
    with pytest.raises(ValueError, match="one of auto, always, never"):
        native.use("fast")
    assert native.mode() == before
    with native.use("never"):
        assert native.mode() == "never" and os.environ["GRANMODEL_NATIVE_CODE"] == "never"
        child = subprocess.run([sys.executable, "-c", "from granmodel.discretisation import native; "
                                "print(native.mode())"], capture_output=True, text=True, timeout=120)
        assert child.stdout.strip() == "never"  # a process started inside the block (a pool's worker)
        with native.use("always"):
            assert native.mode() == "always"
        assert native.mode() == "never"
    assert native.mode() == before and os.environ["GRANMODEL_NATIVE_CODE"] == before
    native.use("never")  # a plain call: for the rest of the process
    try:
        assert native.mode() == "never"
    finally:
        native.use(before)
    assert native.mode() == before
    bad = subprocess.run([sys.executable, "-c", "import granmodel"], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "GRANMODEL_NATIVE_CODE": "sometimes"})
    assert bad.returncode != 0 and "GRANMODEL_NATIVE_CODE must be one of auto, always, never" in bad.stderr


@needs_compiler
def test_a_pickled_numeric_function_loads_its_native_code_again(tmp_path, monkeypatch):
    """A NumericFunction pickled (as for a process pool or Dask) carries the function and its settings, not
    the loaded library: it loads the native code again where it is unpickled and gives the same values."""
    monkeypatch.setenv("GRANMODEL_CACHE_DIR", str(tmp_path))
    xs = np.linspace(0.1, 1.2, 12)
    with native.use("always"):
        num = NumericFunction(_small_function(4.5), native=True, map_size=4, shared=(1,))
        before = num(xs, 2.0)[0]
        clone = pickle.loads(pickle.dumps(num))
        assert clone.native and clone.map_size == 4 and clone.shared == (1,)
        assert np.array_equal(clone(xs, 2.0)[0], before) and clone.is_native
    with native.use("never"):
        assert not clone.is_native and np.array_equal(clone(xs, 2.0)[0], before)
    # and in a new process, from the disk cache alone (no compiler: CC=false would fail)
    script = textwrap.dedent("""
        import pickle, sys
        import numpy as np
        num = pickle.loads(sys.stdin.buffer.read())
        print(num.is_native, repr(float(num(np.linspace(0.1, 1.2, 12), 2.0)[0][5])))
    """)
    run = subprocess.run([sys.executable, "-c", script], input=pickle.dumps(num), capture_output=True,
                         timeout=300, env={**os.environ, "GRANMODEL_CACHE_DIR": str(tmp_path), "CC": "false",
                                           "GRANMODEL_NATIVE_CODE": "always"})
    assert run.returncode == 0, run.stderr.decode()
    assert run.stdout.decode().split() == ["True", repr(float(before[5]))]
