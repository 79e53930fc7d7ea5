"""The package's layout: `__all__` of the public modules, the names `twin` exports, the
records package's re-exports, and an import graph without cycles.
"""
import ast
import functools
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import twin

PACKAGE = Path(twin.__file__).parent

# the package's modules; twin.models, in an installed twin, is the bundled facility files (data)
MODULES = {name: p for p in PACKAGE.glob("**/*.py")
           if not (name := ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"))
           .startswith("twin.models")}
PUBLIC_MODULES = sorted(m for m in MODULES if m != "twin.__main__")  # every module, each with its __all__

# result type -> the module that defines it
RESULT_TYPES = {
    "Mode": "twin.analysis.modes", "LinearModel": "twin.dynamics.linear",
    "Plan": "twin.planning", "Calibration": "twin.analysis.calibration",
    "Tracking": "twin.tracking", "ReferenceMotion": "twin.records.processing",
    "FrequencyResponse": "twin.analysis.frequency_response", "Sensitivity": "twin.analysis.sensitivity",
    "Sweep": "twin.analysis.sweep", "Compensation": "twin.analysis.compensation", "Estimate": "twin.estimation.result",
    "LinearSystem": "twin.dynamics.linear", "Result": "twin.results",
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


def test_records_reexports_its_modules():
    from twin import records
    from twin.records import processing, readers, spectra, writers

    modules = (readers, processing, spectra, writers)
    assert set(records.__all__) == set().union(*(m.__all__ for m in modules))
    for module in modules:
        for name in module.__all__:
            assert getattr(records, name) is getattr(module, name)


@pytest.mark.parametrize("package, modules", [
    ("twin.force_elements", ("soil", "soil_parameters", "joints", "hysteresis", "slide")),
    ("twin.dynamics", ("engine", "equilibrium", "twin.coordinates")),
])
def test_packages_reexport_their_modules(package, modules):
    outer = importlib.import_module(package)
    inner = [importlib.import_module(m if m.startswith("twin.") else f"{package}.{m}") for m in modules]
    assert set(outer.__all__) == set().union(*(m.__all__ for m in inner))
    for module in inner:
        for name in module.__all__:
            assert getattr(outer, name) is getattr(module, name)


def test_moved_names_keep_their_old_homes():
    from twin import analysis, drive, dynamics, force_elements
    from twin.analysis import calibration, equilibrium, linearize
    from twin.dynamics import linear

    assert drive.slide_force is force_elements.slide_force
    assert equilibrium.static_equilibrium is dynamics.static_equilibrium is twin.static_equilibrium
    for name in ("SOIL_PARAMETERS", "soil_variant", "vertical_elements"):
        assert getattr(calibration, name) is getattr(force_elements, name)
    for name in ("LinearModel", "AccelerationJacobian", "INPUT_NAMES", "acceleration_jacobian", "state_names"):
        assert getattr(linearize, name) is getattr(linear, name)
    assert analysis.linearize.linearize is twin.linearize



# twin's packages from the bottom up (a top-level module is its own package): a package imports
# only from its own layer (without a cycle) or from a lower one, lazily inside a function or not.
LAYERS = (
    ("twin.units", "twin.coordinates", "twin.channels", "twin.records", "twin.files", "twin.errors",
     "twin.measurements", "twin.lab_files", "twin.channel_maps"),  # data and vocabulary
    # the model; the servo package is the actuator's model (hydraulics, controller law, its
    # linear loop), whose parameters the facility file's [servo] is read into
    ("twin.force_elements", "twin.sensors", "twin.specimens", "twin.dynamics", "twin.servo", "twin.facility"),
    ("twin.drive", "twin.kernels"),  # inputs and integration
    ("twin.simulation", "twin.results", "twin.energy"),  # runs
    ("twin.analysis", "twin.analytic", "twin.estimation", "twin.planning", "twin.tracking"),  # studies
    ("twin.viz",),
    # the live twin: a session beside a running test, its servers and dashboard; the twin as an FMU
    ("twin.live", "twin.fmu"),
    ("twin.cli", "twin.__main__", "twin"),  # the command line and the package's face
)


ON_ONE_WORKER = pytest.mark.xdist_group("import_graph")  # the tests that parse the modules, on one worker


@functools.cache  # each module parsed once, when a test first asks (not at collection)
def _imports(path, module):
    """``(imported twin module, line)`` for every import of ``module`` (file ``path``), at the top
    or lazily."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            source = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                found.add((f"{source}.{alias.name}" if f"{source}.{alias.name}" in MODULES else source, node.lineno))
        elif isinstance(node, ast.Import):
            found.update((alias.name, node.lineno) for alias in node.names)
    return {(name, line) for name, line in found if name in MODULES and name != module}


def _graph():
    """``{module: the twin modules it imports}``."""
    return {module: {name for name, _ in _imports(path, module)} for module, path in MODULES.items()}


def _package(module: str) -> str:
    """The top-level subpackage (or module) of twin that holds ``module``."""
    return ".".join(module.split(".")[:2])


def _cycles(graph):
    """The cycles of ``graph`` found from each node, each once (lists of nodes from its
    smallest, first = last)."""
    def cycle_from(start):
        stack, seen = [(start, [start])], set()
        while stack:
            node, trail = stack.pop()
            for target in sorted(graph.get(node, ())):
                if target == start:
                    return trail + [start]
                if target not in seen:
                    seen.add(target)
                    stack.append((target, trail + [target]))
        return None

    return [c for c in map(cycle_from, sorted(graph)) if c and c[0] == min(c)]


def _package_edges():
    """``{(package, imported package): ["module:line -> module", ...]}`` across packages."""
    edges = {}
    for module, path in MODULES.items():
        for target, line in sorted(_imports(path, module)):
            if _package(module) != _package(target):
                edges.setdefault((_package(module), _package(target)), []).append(f"{module}:{line} -> {target}")
    return edges


@ON_ONE_WORKER
def test_no_import_cycle():
    # lazy imports count: a cycle held together by one is still a cycle (results -> viz ->
    # results was one until write_atomic left results)
    graph = _graph()
    assert _cycles(graph) == []
    assert "twin.coordinates" in graph["twin.viz.plots.histories"]  # the graph does see imports


@ON_ONE_WORKER
def test_no_import_cycle_between_packages():
    edges = _package_edges()
    graph = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
    cycles = _cycles(graph)
    assert cycles == [], "\n".join(" -> ".join(c) + ": " + "; ".join(edges[a, b][0] for a, b in zip(c, c[1:]))
                                    for c in cycles)


@ON_ONE_WORKER
def test_layers_import_only_downwards():
    layer = {package: i for i, packages in enumerate(LAYERS) for package in packages}
    packages = {_package(m) for m in MODULES}
    assert packages <= set(layer), f"packages in no layer: {sorted(packages - set(layer))}"
    upward = [line for (a, b), where in sorted(_package_edges().items())
              if layer[b] > layer[a] for line in where]
    assert upward == [], "upward imports:\n" + "\n".join(upward)


@ON_ONE_WORKER
def test_the_checks_see_a_cycle_and_an_upward_import():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert ("twin.simulation", "twin.records") in _package_edges()  # a lazy import inside a function too:
    assert any(line.startswith("twin.drive:") and line.endswith("twin.servo.drive")
               for line in _package_edges()["twin.drive", "twin.servo"])


def test_import_twin_loads_no_viewer_plotter_or_sympy():
    code = ("import sys, twin; print(sorted(m for m in ('twin.viz', 'meshcat', 'matplotlib', 'sympy')"
            " if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=PACKAGE.parent)
    assert out.stdout.strip() == "[]"
