"""The documentation: README.md and the site of docs/ (mkdocs.yml) build, run and quote true figures.

The rules:
- The site builds with ``mkdocs build --strict`` (every warning an error: broken links and
  anchors, docstrings griffe cannot read, pages outside the nav, unknown ``{{ fig.NAME }}``).
- Every fenced block of README.md and docs/**/*.md runs, the blocks of one page in order, in one
  Python namespace and one fresh working directory (so files a block writes stay in tmp):
  ``python`` blocks are executed; in ``bash``/``console`` blocks each line that is a ``twin ...``
  command runs through `twin.cli.main` and must exit 0, or N when the line ends with
  ``# exit N``. Other lines are not run: installs and virtualenvs (``pip install``,
  ``python3 -m venv``: CI runs them), ``mkdocs`` (the build test below runs it), ``python
  bench/...`` (speed belongs in bench/). A block is skipped only when the line before its fence
  is ``<!-- not run: REASON -->``, the reason visible in the source.
- The figures the pages quote are ``{{ fig.NAME }}`` of docs/generated/figures.json; each group
  of docs/generate.py is recomputed here and must print the same digits. Timings are not
  recomputed: the speed table is docs/generated/speed.md, written by bench/readme.py; here only
  its consistency and the README's copy of it are checked.
"""
import functools
import html
import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = sorted(p for p in (ROOT / "docs").rglob("*.md") if "generated" not in p.parts)
FENCE = re.compile(r"^```([\w-]*)\n(.*?)^```$", re.MULTILINE | re.DOTALL)
NOT_RUN = re.compile(r"<!-- not run: (?P<reason>[^>]+?) -->\s*$")
EXIT = re.compile(r"#\s*exit (\d+)\s*$")
SKIPPED_COMMANDS = ("pip ", "python3 -m venv", "mkdocs ", ".venv/bin/mkdocs ", "python bench/", "apt-get ")


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


hooks = _load("docs_hooks", ROOT / "docs" / "hooks.py")
generate = _load("docs_generate", ROOT / "docs" / "generate.py")
sys.path.insert(0, str(ROOT / "bench"))
try:
    import readme as bench_readme  # bench/readme.py (it imports bench/realtime.py)
finally:
    sys.path.remove(str(ROOT / "bench"))


@functools.cache
def blocks(path):
    """(language, code, reason it is not run or None) of each fenced block of `path`, in order."""
    text = path.read_text(encoding="utf-8")
    if path != README:
        text = hooks.render(text, str(path))  # the page as the site shows it
    found = []
    for match in FENCE.finditer(text):
        line_before = text[:match.start()].rstrip("\n").rpartition("\n")[2]
        skip = NOT_RUN.search(line_before)
        found.append((match.group(1), match.group(2), skip.group("reason") if skip else None))
    return found


def twin_commands(code):
    """(argv after `twin`, expected exit code) of each `twin ...` line of a shell block."""
    commands = []
    for line in code.splitlines():
        line = line.strip()
        if not line or line.startswith("#") or line.startswith(SKIPPED_COMMANDS) or "pip install" in line:
            continue
        expected = EXIT.search(line)
        argv = shlex.split(line, comments=True)
        assert argv[0] == "twin", f"a shell line that is neither a twin command nor exempt: {line!r}"
        commands.append((argv[1:], int(expected.group(1)) if expected else 0))
    return commands


@pytest.mark.parametrize("path", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_code_blocks_run(path, tmp_path, monkeypatch, capsys):
    from twin.cli import main

    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs:{path.name}"}
    for number, (language, code, reason) in enumerate(blocks(path), 1):
        where = f"{path.relative_to(ROOT)}, block {number}"
        if reason is not None:
            continue
        if language == "python":
            exec(compile(code, where, "exec"), namespace)
        elif language in ("bash", "console", "sh"):
            for argv, expected in twin_commands(code):
                assert main(argv) == expected, f"{where}: twin {shlex.join(argv)} (output: {capsys.readouterr()})"


def test_skipped_blocks_are_few():
    skipped = [(p.name, reason) for p in [README, *PAGES] for _, _, reason in blocks(p) if reason]
    assert len(skipped) <= 2, skipped


def test_site_builds_strict(tmp_path):
    import twin

    # the hooks import the same twin as this test does (the installed one, or a checkout's on PYTHONPATH)
    here = str(Path(twin.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([here, os.environ.get("PYTHONPATH", "")]),
               NO_MKDOCS_2_WARNING="1")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    cli = (tmp_path / "site" / "cli" / "index.html").read_text(encoding="utf-8")
    from twin.cli import build_parser

    for name, _, command in hooks._subcommands(build_parser()):
        for action in command._actions:
            for flag in action.option_strings:
                assert flag in cli, f"the CLI reference lacks twin {name} {flag}"
    # each notebook is a tutorial page with its committed outputs: every text line, every figure
    for notebook in sorted((ROOT / "notebooks").glob("*.ipynb")):
        folder = tmp_path / "site" / "notebooks" / notebook.stem
        page = html.unescape(re.sub(r"<[^>]+>", "", (folder / "index.html").read_text(encoding="utf-8")))
        outputs = [o for c in json.loads(notebook.read_text(encoding="utf-8"))["cells"] for o in c.get("outputs", [])]
        lines = {line.strip() for o in outputs if o["output_type"] == "stream" for line in "".join(o["text"]).splitlines()}
        assert [line for line in sorted(lines) if line not in page] == [], notebook.name
        figures = sum("image/png" in o.get("data", {}) for o in outputs)
        assert figures and sorted(folder.glob("figure-*.png")) == [folder / f"figure-{k + 1}.png" for k in range(figures)]
        assert (folder / notebook.name).read_bytes() == notebook.read_bytes()  # to download


# ----------------------------------------------------------------------------- figures

FIGURES = json.loads((ROOT / "docs" / "generated" / "figures.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def recomputed(request):
    """Each group's figures, computed when a test first asks (the groups share their runs; the
    compensation is the session's, which test_compensation's bar test reads too)."""
    runs, done = generate.Runs(lambda: request.getfixturevalue("el_centro_compensation")), {}

    def figures(group):
        if group not in done:
            done[group] = group(runs)
        return done[group]

    return figures


# The groups share their runs (`recomputed`), so their tests run on one worker, with test_compensation's
# bar test that reads the same compensation.
@pytest.mark.xdist_group("el_centro_compensation")
@pytest.mark.parametrize("group", generate.GROUPS, ids=lambda g: g.__name__)
def test_generated_figures_hold(group, recomputed):
    stale = {name: (FIGURES.get(name), value) for name, value in recomputed(group).items()
             if FIGURES.get(name) != value}
    assert not stale, f"docs/generated/figures.json (file, recomputed): {stale}; rerun python docs/generate.py"


@pytest.mark.xdist_group("el_centro_compensation")  # it reads every group's figures
def test_every_generated_figure_has_a_group_and_a_page(recomputed):
    names = {name for group in generate.GROUPS for name in recomputed(group)}
    used = {name for page in PAGES for name in hooks.FIGURE.findall(page.read_text(encoding="utf-8"))}
    assert set(FIGURES) == names, "figures.json holds figures no group computes, or lacks some"
    assert set(FIGURES) - used == set(), "figures no page quotes"


def test_readme_quotes_the_generated_files():
    text = README.read_text(encoding="utf-8")
    assert "```text\n" + FIGURES["limit_table"] + "\n```" in text, "README.md: twin simulate's limit table"
    speed = (ROOT / "docs" / "generated" / "speed.md").read_text(encoding="utf-8")
    assert bench_readme.format_table(bench_readme.parse_table(text)) + "\n" == speed, \
        "README.md's speed table is not docs/generated/speed.md (python bench/readme.py writes both)"


def test_readme_is_short():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 150


def test_cli_reference_and_layout_are_generated():
    reference = hooks.cli_reference()
    for command in ("simulate", "check", "modes", "frf", "view", "estimate", "compensate", "fmu", "identify",
                    "live", "replay"):
        assert f"## `twin {command}`" in reference
    tree = hooks.layout_tree()
    for module in ROOT.joinpath("twin").rglob("*.py"):
        if not module.name.startswith("_"):
            assert f" {module.name}" in tree or tree.startswith(module.name), module


# ----------------------------------------------------------------------------- the speed table

def test_speed_table_is_one_measurement_in_bench_readme_format():
    # bench/readme.py reads the table and writes it back unchanged; each row's derived columns
    # follow from its wall time (within that figure's rounding to 1 ms) and evaluations
    text = README.read_text(encoding="utf-8")
    cells = bench_readme.parse_table(text)
    assert bench_readme.rewrite(text, cells) == text
    t_end = 40.0  # bench/readme.py's default --t-end, which the README's heading states
    assert "40 s of El Centro" in text
    walls = {}
    for drive, kernel, wall, real_time, evaluations, per_evaluation, speedup in cells:
        wall = float(wall.removesuffix(" s"))
        low, high = wall - 5e-4, wall + 5e-4
        count = int(evaluations.replace(" ", ""))
        assert t_end / high - 0.5 <= float(real_time.removesuffix("×")) <= t_end / low + 0.5
        digits = len(per_evaluation.partition(".")[2])
        assert 1e6 * low / count - 0.5 * 10 ** -digits <= float(per_evaluation) \
            <= 1e6 * high / count + 0.5 * 10 ** -digits
        walls[drive, kernel] = (low, high)
        if kernel == "compiled":
            (p_low, p_high), value = walls[drive, "python"], float(speedup.removesuffix("×"))
            assert p_low / high - 0.05 <= value <= p_high / low + 0.05


def test_bench_readme_reports_drift():
    cells = bench_readme.parse_table(README.read_text(encoding="utf-8"))
    row = {tuple(r[:2]): r for r in cells}
    factor = float(row["force", "python"][3].rstrip("×"))
    evaluations = row["stroke", "compiled"][4]
    slow = f"{factor / 2.2:.0f}×"  # over 2x slower than the README says (as the table rounds it)
    apart = factor / float(slow.rstrip("×"))
    assert apart > 2.0
    slower = [(*r[:3], slow, *r[4:]) if r[:2] == ("force", "python") else r for r in cells]
    recounted = [(*r[:4], "1", *r[5:]) if r[:2] == ("stroke", "compiled") else r for r in cells]
    assert bench_readme.drift(cells, cells, 2.0) == []
    assert bench_readme.drift(cells, slower, 2.0) == [
        f"force / python: real-time factor {factor:.0f}× in the README, measured {slow} (more than 2x apart)"]
    assert bench_readme.drift(cells, slower, 1.01 * apart) == []
    assert bench_readme.drift(cells, recounted, 2.0) == [
        f"stroke / compiled: rhs evaluations {evaluations} in the README, measured 1"]
    with pytest.raises(ValueError, match="no speed table between the markers"):
        bench_readme.parse_table(README.read_text(encoding="utf-8").replace(bench_readme.END, ""))


def test_a_notebook_output_the_site_cannot_show_fails_the_build():
    """An error output (or another kind the page would leave out) is refused, not dropped."""
    cell = {"cell_type": "code", "source": ["1 / 0"], "outputs": [
        {"output_type": "error", "ename": "ZeroDivisionError", "evalue": "division by zero", "traceback": []}]}
    notebook = {"cells": [{"cell_type": "markdown", "source": ["# A notebook"]}, cell]}
    with pytest.raises(ValueError, match=r"broken\.ipynb: an output the site cannot show \(error, \[\]\)"):
        hooks.notebook_markdown(notebook, "broken")
    cell["outputs"] = [{"output_type": "stream", "name": "stdout", "text": ["shown\n"]}]
    markdown, figures = hooks.notebook_markdown(notebook, "broken")
    assert "```text\nshown\n```" in markdown and figures == []
