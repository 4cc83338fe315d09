"""The getting-started notebook (examples/getting_started.ipynb) executes from top to bottom.

The notebook is stored without outputs; this test runs it in a fresh kernel of the interpreter running
the tests, in an empty temporary working directory (the notebook finds the example configs through
$GRANMODEL_EXAMPLES and writes only into its own temporary folder), and checks what its key cells
claim: the hand conversion to SI units agrees with granmodel's (the notebook asserts it to 1e-12 and
prints both), the plot cells display figures, no cell writes an unexpected warning, and nothing is
left behind in the working directory or in examples/.
"""
import re
import time
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import NATIVE_KERNEL_NAME, KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError
from traitlets import default

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOTEBOOK = EXAMPLES / "getting_started.ipynb"

#: Per-cell limit (s); the whole notebook takes about 20 s on a 2-core machine.
CELL_TIMEOUT = 240

#: Cells whose displayed value is a figure (granmodel's plot functions return a matplotlib Figure).
PLOT_CALLS = ("result.plot()", 'grid.plot("T_sqrt_base")', "moving.plot()", "sol.plot(OUT", "sheared.plot()")

#: Kernel stderr that is known and harmless: tqdm.auto (imported by granmodel.studies.sweep) warns in a
#: kernel without ipywidgets, which granmodel does not require.
KNOWN_STDERR = (re.compile(r"TqdmWarning: IProgress not found"),)


class ThisInterpreterKernel(AsyncKernelManager):
    """The python3 kernel of the interpreter running the tests (ipykernel's own kernel spec, started with
    sys.executable), never a 'python3' kernelspec installed elsewhere (a user's, another environment's)
    that might start a Python without this granmodel."""

    @default("kernel_spec_manager")
    def _native_kernel_only(self):
        return KernelSpecManager(kernel_dirs=[], ensure_native_kernel=True)


def _code_cell(nb, marker: str):
    cells = [c for c in nb.cells if c.cell_type == "code" and marker in c.source]
    assert len(cells) == 1, f"expected one code cell containing {marker!r}, found {len(cells)}"
    return cells[0]


def _stdout(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream" and o.name == "stdout")


def test_notebook_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "the notebook has no code cells"
    with_outputs = [i for i, c in enumerate(code) if c.outputs or c.execution_count is not None]
    assert not with_outputs, f"code cells {with_outputs} are stored with outputs: clear them before committing"
    assert nb.metadata["kernelspec"]["name"] == NATIVE_KERNEL_NAME


def test_getting_started_notebook_executes(tmp_path, monkeypatch):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    workdir = tmp_path / "cwd"
    workdir.mkdir()
    examples_before = sorted(p.name for p in EXAMPLES.iterdir())
    monkeypatch.setenv("GRANMODEL_EXAMPLES", str(EXAMPLES))  # inherited by the kernel
    client = NotebookClient(nb, kernel_manager_class=ThisInterpreterKernel, kernel_name=NATIVE_KERNEL_NAME,
                            timeout=CELL_TIMEOUT, startup_timeout=120, allow_errors=False,
                            resources={"metadata": {"path": str(workdir)}})
    t0 = time.perf_counter()
    failure = None
    try:
        client.execute()
    except CellExecutionError as exc:  # the failing cell and its traceback
        failure = str(exc)
    if failure is not None:
        pytest.fail(f"the notebook failed:\n{failure}", pytrace=False)
    elapsed = time.perf_counter() - t0
    print(f"getting_started.ipynb executed in {elapsed:.1f} s")

    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code), "not every code cell ran"
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]

    # the hand conversion: u·(σg)^½ and m_t u_t·ρ_p σ (σg)^½ printed beside granmodel's pint values
    hand = _stdout(_code_cell(nb, "u_by_hand = "))
    speeds = re.search(r"by hand ([\d.]+) m/s, granmodel ([\d.]+) m/s", hand)
    flows = re.search(r"mass flow by hand ([\d.]+) kg/\(m·s\), granmodel ([\d.]+) kg/\(m·s\)", hand)
    assert speeds and flows, f"the conversion cell did not print both conversions:\n{hand}"
    assert speeds.group(1) == speeds.group(2) and flows.group(1) == flows.group(2)
    # 2 mm grains at 40 Hz on examples/conveyor_harmonic.toml convey at ≈ 0.0835 m/s (issue 12: ≈ 0.083 m/s)
    assert abs(float(speeds.group(1)) - 0.0835) < 1e-3

    # every plot cell displays a figure
    for marker in PLOT_CALLS:
        cell = _code_cell(nb, marker)
        assert any("image/png" in o.get("data", {}) for o in cell.outputs), f"cell '{marker}' shows no figure"

    # the plugins the notebook lists and uses are registered
    listing = _stdout(_code_cell(nb, "reg.describe()"))
    for name in ("sheared_isotropic", "isotropic_cs", "random_array", "carnahan_starling"):
        assert re.search(rf"^\s+{name}\s", listing, re.MULTILINE), f"plugin {name} not listed:\n{listing}"

    # no warnings or other stderr beyond the known one
    stderr = [o.text for c in code for o in c.outputs if o.output_type == "stream" and o.name == "stderr"]
    unexpected = [text for text in stderr if not any(p.search(text) for p in KNOWN_STDERR)]
    assert not unexpected, "cells wrote to stderr:\n" + "\n".join(unexpected)

    # nothing written outside the notebook's own temporary folder (removed by its last cell)
    assert not list(workdir.iterdir()), f"the notebook left files in its working directory: {list(workdir.iterdir())}"
    assert sorted(p.name for p in EXAMPLES.iterdir()) == examples_before, "the notebook wrote into examples/"
