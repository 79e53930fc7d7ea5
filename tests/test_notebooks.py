"""Every notebook in notebooks/ runs top to bottom: their cells assert their own checks.

The cells run in this worker's interpreter, each notebook in a fresh namespace with the
notebook's folder as the working directory, as a kernel would run them: a kernel per notebook
cost ~2.5 s of start-up and imports each (10 notebooks, ~25 s of the suite's CPU). Their
committed outputs come from a real kernel: ``jupyter nbconvert --to notebook --execute
--inplace notebooks/*.ipynb`` (``pip install ".[notebooks]"``).
"""
import json
import tempfile
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def code_cells(path: Path) -> list:
    """The source of each code cell of the notebook at ``path``, in order."""
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.chdir(path.parent)
    namespace = {"__name__": "__main__"}
    try:
        for k, source in enumerate(code_cells(path)):
            exec(compile(source, f"{path.name}, code cell {k + 1}", "exec"), namespace)
    finally:
        plt.close("all")
        for value in namespace.values():  # as the kernel's end would, not at a later test's garbage collection
            if isinstance(value, tempfile.TemporaryDirectory):
                value.cleanup()


def test_notebooks_are_committed_with_outputs():
    for path in NOTEBOOKS:
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        code = [c for c in cells if c["cell_type"] == "code" and "".join(c["source"]).strip()]
        assert code, f"{path.name} has no code"
        assert all(c.get("execution_count") for c in code), f"{path.name}: a code cell was not executed"
        outputs = [o for c in code for o in c.get("outputs", [])]
        assert not [o for o in outputs if o.get("output_type") == "error"], f"{path.name}: committed with an error"
        # every notebook draws its figures through twin.viz.plots: they must be in the file
        assert any("image/png" in o.get("data", {}) for o in outputs), f"{path.name}: no figure committed"
        assert "matplotlib" not in "".join(code_cells(path)), f"{path.name}: plots belong in twin.viz.plots"
