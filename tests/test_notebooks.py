"""Every notebook in notebooks/ runs top to bottom: their cells assert their own checks."""
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    notebook = nbformat.read(path, as_version=4)
    # a fresh kernel per notebook; once its last cell has replied (all outputs in), it is killed:
    # a graceful shutdown only spends ~1 s of CPU tearing down its interpreter
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3", shutdown_kernel="immediate",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError on the first failing cell or assertion


def test_notebooks_are_committed_with_outputs():
    for path in NOTEBOOKS:
        notebook = nbformat.read(path, as_version=4)
        code = [c for c in notebook.cells if c.cell_type == "code" and c.source.strip()]
        assert code, f"{path.name} has no code"
        assert all(c.get("execution_count") for c in code), f"{path.name}: a code cell was not executed"
        outputs = [o for c in code for o in c.get("outputs", [])]
        assert not [o for o in outputs if o.get("output_type") == "error"], f"{path.name}: committed with an error"
        # every notebook draws its figures through twin.viz.plots: they must be in the file
        assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name}: no figure committed"
        assert "matplotlib" not in "".join(c.source for c in code), f"{path.name}: plots belong in twin.viz.plots"
