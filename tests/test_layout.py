"""The package's layout: `__all__` of the public modules, the names `twin` exports, the
records package's re-exports, and an import graph without cycles.
"""
import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import twin

PACKAGE = Path(twin.__file__).parent

PUBLIC_MODULES = [
    "twin", "twin.files", "twin.records", "twin.records.readers", "twin.records.processing",
    "twin.sensors", "twin.tracking", "twin.planning", "twin.analysis.calibration",
    "twin.analysis.sensitivity", "twin.analysis.sweep", "twin.analysis.modes", "twin.analytic",
    "twin.analytic.paper", "twin.analytic.rigid_body", "twin.analytic.design_model", "twin.viz",
    "twin.viz.plots", "twin.viz.scene", "twin.viz.server", "twin.viz.viewer",
]

# result type -> the module that defines it
RESULT_TYPES = {
    "Mode": "twin.analysis.modes", "LinearModel": "twin.analysis.linearize",
    "Plan": "twin.planning", "Calibration": "twin.analysis.calibration",
    "Tracking": "twin.tracking", "ReferenceMotion": "twin.records.processing",
    "FrequencyResponse": "twin.analysis.modes", "Sensitivity": "twin.analysis.sensitivity",
}


@pytest.mark.parametrize("name", PUBLIC_MODULES)
def test_every_name_in_all_exists(name):
    module = importlib.import_module(name)
    names = module.__all__
    assert len(names) == len(set(names)), f"{name}.__all__ lists a name twice"
    missing = [n for n in names if not hasattr(module, n)]
    assert missing == [], f"{name}.__all__ names {missing}, which {name} does not define"


def test_twin_exports_the_result_types():
    for name, home in RESULT_TYPES.items():
        assert name in twin.__all__
        assert getattr(twin, name) is getattr(importlib.import_module(home), name)


def test_records_reexports_readers_processing_and_writers():
    from twin import records
    from twin.records import processing, readers, writers

    assert set(records.__all__) == set(readers.__all__) | set(processing.__all__) | set(writers.__all__)
    for module in (readers, processing, writers):
        for name in module.__all__:
            assert getattr(records, name) is getattr(module, name)


MODULES = {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"): p
           for p in PACKAGE.glob("**/*.py")}


def _imports(path, module):
    """Every twin module that ``module`` (file ``path``) imports, at the top or lazily."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            source = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                found.add(f"{source}.{alias.name}" if f"{source}.{alias.name}" in MODULES else source)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name in MODULES and name != module}


def test_no_import_cycle():
    # lazy imports count: a cycle held together by one is still a cycle (results -> viz ->
    # results was one until write_atomic left results)
    graph = {module: _imports(path, module) for module, path in MODULES.items()}

    def cycle_from(start):
        stack, seen = [(start, [start])], set()
        while stack:
            module, trail = stack.pop()
            for target in graph[module]:
                if target == start:
                    return trail + [start]
                if target not in seen:
                    seen.add(target)
                    stack.append((target, trail + [target]))
        return None

    cycles = [c for c in map(cycle_from, sorted(graph)) if c]
    assert cycles == []
    assert "twin.results" in graph["twin.viz.plots.histories"]  # the graph does see imports


def test_import_twin_loads_no_viewer_plotter_or_sympy():
    code = ("import sys, twin; print(sorted(m for m in ('twin.viz', 'meshcat', 'matplotlib', 'sympy')"
            " if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent)
    assert out.stdout.strip() == "[]"
