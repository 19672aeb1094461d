"""The calibration notebooks run end to end (small settings), and are committed without outputs."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "calibration"
NAMES = ("fit_scaling_law.ipynb", "fit_branching_rings.ipynb", "infer_speed.ipynb")


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    d = tmp_path_factory.mktemp("notebooks")
    mp = pytest.MonkeyPatch()
    mp.setenv("GLASSFRAC_NOTEBOOK_SMALL", "1")
    # The two fitting notebooks share the extraction cache and, through JAX's persistent
    # compilation cache, the compiled MAP solver and sampler: each kernel is a new process.
    mp.setenv("GLASSFRAC_NOTEBOOK_CACHE", str(d / "extraction"))
    mp.setenv("JAX_COMPILATION_CACHE_DIR", str(d / "jax"))
    mp.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
    mp.setenv("MPLBACKEND", "Agg")
    yield d
    mp.undo()


@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, kernel_env):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors


@pytest.mark.parametrize("name", NAMES)
def test_notebook_committed_without_outputs(name):
    nbformat = pytest.importorskip("nbformat")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert not cell.get("outputs") and cell.get("execution_count") is None, name
