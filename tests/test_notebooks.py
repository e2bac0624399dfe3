"""The teaching notebooks in docs/notebooks run from top to bottom (nbclient, a real Jupyter kernel).

Each is stored without outputs and runs on small inputs (d18, frames 0-59). Every notebook ends with a
check cell that asserts what it taught (the fit's error, the matcher's path, the edit's residual), so
that a notebook that runs but shows something wrong fails too. The 3D cells use pyvista's static
notebook backend, which renders off screen (pytest-xvfb gives it a display).
"""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "docs" / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks_and_they_are_stored_without_outputs():
    assert len(NOTEBOOKS) >= 3
    for path in NOTEBOOKS:
        nb = nbformat.read(str(path), as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert code and all(not c.outputs and c.execution_count is None for c in code), path.name


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_notebook_runs_without_an_error(path, tmp_path):
    nb = nbformat.read(str(path), as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, with the cell and its traceback, on any error
    images = sum(1 for c in nb.cells if c.cell_type == "code" for o in c.outputs
                 if o.get("output_type") in ("display_data", "execute_result") and "image/png" in o.get("data", {}))
    assert images >= 2, f"{path.name} drew {images} pictures"
