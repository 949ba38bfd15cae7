"""The example notebooks (``examples/*.ipynb``) run, top to bottom, in a fresh kernel.

They are stored without outputs and executed here with nbclient in a ``python3`` kernel
that is this interpreter (so they use the pneumri under test), each cell within a
timeout; a notebook that raises fails its test. Without nbclient, nbformat or ipykernel
(the ``test`` extra has them) the execution tests are skipped, saying which is missing."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
NOTEBOOKS = sorted(EXAMPLES.glob("*.ipynb"))
#: The notebooks the documentation promises (issue 16): a paper figure, a Monte Carlo
#: sweep on a Dask LocalCluster, a step-API loop; (issue 26) the Gymnasium environment, the linear models, the FMI units.
REQUIRED = {
    "fig6_tracking_errors.ipynb",
    "monte_carlo_dask.ipynb",
    "step_api_loop.ipynb",
    "gym_track.ipynb",
    "linearize_margins.ipynb",
    "fmu_cosim.ipynb",
}
#: Seconds any one cell may take (the slowest notebook runs in about ten seconds).
CELL_TIMEOUT = 600


def _missing() -> list[str]:
    return [m for m in ("nbclient", "nbformat", "ipykernel") if importlib.util.find_spec(m) is None]


def test_the_notebooks_exist():
    assert REQUIRED <= {p.name for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
    for i, cell in enumerate(nb["cells"]):
        if cell["cell_type"] == "code":
            assert cell.get("outputs") == [], f"cell {i} of {path.name} has outputs"
            assert cell.get("execution_count") is None, f"cell {i} of {path.name} was run"


@pytest.fixture
def python3_kernel(tmp_path, monkeypatch):
    """A ``python3`` kernel spec that runs this interpreter, first on the Jupyter path."""
    spec = tmp_path / "jupyter" / "kernels" / "python3"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    kernel = {"argv": argv, "display_name": "Python 3", "language": "python"}
    (spec / "kernel.json").write_text(json.dumps(kernel))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend
    return "python3"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs(path, python3_kernel):
    missing = _missing()
    if missing:
        pytest.skip(
            f"{', '.join(missing)} not installed (pip install -e '.[test]'): the notebooks "
            "are not executed"
        )
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name=python3_kernel,
        resources={"metadata": {"path": str(EXAMPLES)}},
    )
    client.execute()  # raises CellExecutionError naming the cell and its traceback
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors, errors
