"""MkDocs hooks: the pages' generated parts, so that they cannot go stale.

- ``<!-- twin:cli -->`` becomes the reference of every ``twin`` command and option, read from
  the argparse parser of `twin.cli` (`cli_reference`).
- ``<!-- twin:layout -->`` becomes the tree of the package ``twin/``, each module with the first
  line of its docstring, read from the source without importing it (`layout_tree`).
- ``<!-- twin:public -->`` becomes the table of `twin`'s public names (``twin.__all__``), each
  linked to its documentation where it is defined.
- ``{{ fig.NAME }}`` becomes the figure NAME of ``docs/generated/figures.json``, written by
  ``python docs/generate.py`` and recomputed by tests/test_docs.py; an unknown name fails the build.
- Each notebook of ``notebooks/`` is a page (a tutorial): its committed cells and outputs as
  Markdown (`notebook_markdown`), its figures as PNG files beside it, the notebook itself to
  download (read here from the .ipynb's JSON: a converter such as mkdocs-jupyter's nbconvert
  cost ~3 s of the build and its imports).
"""
from __future__ import annotations

import argparse
import ast
import base64
import json
import re
from pathlib import Path, PurePosixPath

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "generated" / "figures.json"
FIGURE = re.compile(r"\{\{ fig\.([A-Za-z0-9_]+) \}\}")


def _subcommands(parser: argparse.ArgumentParser):
    """(name, help, subparser) of each command of `parser`, in the parser's order."""
    for action in parser._actions:  # argparse keeps its sub-commands only here
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: choice.help for choice in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name, ""), sub


def _option_row(action) -> str:
    """One Markdown table row: the option's flags and metavar, its help, its default and choices."""
    if action.option_strings:
        flags = ", ".join(action.option_strings)
        if action.nargs != 0:
            metavar = action.metavar or action.dest.upper()
            metavar = " ".join(metavar) if isinstance(metavar, tuple) else metavar
            flags += f" {metavar}"
    else:
        flags = action.metavar or action.dest
    notes = []
    if action.choices:
        notes.append("one of " + ", ".join(f"`{c}`" for c in action.choices))
    if action.option_strings and action.nargs != 0 and action.default not in (None, argparse.SUPPRESS):
        notes.append(f"default `{action.default}`")
    text = (action.help or "").replace("|", "\\|")
    if notes:
        text += " (" + "; ".join(notes) + ")"
    return f"| `{flags}` | {text} |"


def cli_reference() -> str:
    """Markdown: each ``twin`` command with its options, from `twin.cli.build_parser`."""
    from twin.cli import build_parser

    parser = build_parser()
    lines = ["| option | meaning |", "|---|---|"]
    lines += [_option_row(a) for a in parser._actions if not isinstance(a, argparse._SubParsersAction)]
    for name, help_text, sub in _subcommands(parser):
        lines += ["", f"## `twin {name}`", "", f"{help_text[:1].upper()}{help_text[1:]}.", "",
                  "```text", sub.format_usage().strip(), "```", "",
                  "| option | meaning |", "|---|---|"]
        lines += [_option_row(a) for a in sub._actions if a.dest != "help"]
    return "\n".join(lines)


def public_names() -> str:
    """Markdown: each name of ``twin.__all__``, its kind and a link to where it is documented."""
    import inspect

    import twin

    lines = ["| name | what | defined in |", "|---|---|---|"]
    for name in twin.__all__:
        obj = getattr(twin, name)
        home = f"{obj.__module__}.{obj.__qualname__}"
        summary = (inspect.getdoc(obj) or "").split("\n\n")[0].replace("\n", " ").replace("|", "\\|")
        summary = summary.partition(". ")[0].rstrip(".")
        lines.append(f"| [`twin.{name}`][{home}] | {summary} | `{obj.__module__}` |")
    return "\n".join(lines)


def _first_line(path: Path) -> str:
    """The first sentence of the module docstring of `path` (its first paragraph, joined)."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    paragraph = " ".join(doc.strip().split("\n\n")[0].split())
    sentence, stop, _ = paragraph.partition(". ")
    return sentence + ("." if stop else "")


def layout_tree(package: Path = ROOT / "twin") -> str:
    """A text tree of `package`: each module and package with its docstring's first line."""
    lines = []

    def walk(folder: Path, depth: int):
        for path in sorted(folder.iterdir()):
            if path.name.startswith(("_", ".")) and path.name != "__main__.py":
                continue
            if path.is_dir() and (path / "__init__.py").exists():
                lines.append((depth, f"{path.name}/", _first_line(path / "__init__.py")))
                walk(path, depth + 1)
            elif path.suffix == ".py":
                lines.append((depth, path.name, _first_line(path)))

    lines.append((0, f"{package.name}/", _first_line(package / "__init__.py")))
    walk(package, 1)
    width = max(2 * depth + len(name) for depth, name, _ in lines) + 2
    return "\n".join(f"{'  ' * depth + name:<{width}}{doc}".rstrip() for depth, name, doc in lines)


def figures() -> dict:
    return json.loads(FIGURES.read_text(encoding="utf-8"))


def render(markdown: str, where: str = "page") -> str:
    """`markdown` with the generated parts filled in (see the module's docstring)."""
    if "<!-- twin:cli -->" in markdown:
        markdown = markdown.replace("<!-- twin:cli -->", cli_reference())
    if "<!-- twin:layout -->" in markdown:
        markdown = markdown.replace("<!-- twin:layout -->", "```text\n" + layout_tree() + "\n```")
    if "<!-- twin:public -->" in markdown:
        markdown = markdown.replace("<!-- twin:public -->", public_names())
    values = figures()
    unknown = sorted({name for name in FIGURE.findall(markdown) if name not in values})
    if unknown:
        raise ValueError(f"{where}: figures {unknown} are not in {FIGURES} (run python docs/generate.py)")
    return FIGURE.sub(lambda m: str(values[m.group(1)]), markdown)


def _fenced(language: str, text: str) -> str:
    """``text`` in a fenced block of ``language``, its fence longer than any run of backticks in it."""
    fence = "`" * max(3, 1 + max((len(run) for run in re.findall(r"`+", text)), default=0))
    return f"{fence}{language}\n{text.rstrip()}\n{fence}"


def notebook_markdown(notebook: dict, stem: str) -> tuple[str, list]:
    """(Markdown, [(file name, PNG bytes)]) of a notebook's JSON: its Markdown cells as written
    (a link to ``{stem}/{stem}.ipynb`` under the title), each code cell in a ``python`` block
    followed by its outputs (text in ``text`` blocks, each PNG figure as an image
    ``{stem}/figure-N.png`` beside the page)."""
    parts, figures = [], []
    for cell in notebook["cells"]:
        source = "".join(cell["source"])
        if cell["cell_type"] == "markdown":
            parts.append(source)
            continue
        if cell["cell_type"] != "code" or not source.strip():
            continue
        parts.append(_fenced("python", source))
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if output["output_type"] == "stream":
                parts.append(_fenced("text", "".join(output["text"])))
            elif "image/png" in data:
                name = f"figure-{len(figures) + 1}.png"
                figures.append((name, base64.b64decode("".join(data["image/png"]))))
                parts.append(f"![figure {len(figures)}]({stem}/{name})")
            elif "text/plain" in data:
                parts.append(_fenced("text", "".join(data["text/plain"])))
            else:  # an error, or a kind of output this page would leave out
                raise ValueError(f"{stem}.ipynb: an output the site cannot show ({output['output_type']}, "
                                 f"{sorted(data)})")
    download = f"[Download the notebook]({stem}/{stem}.ipynb) (executed: the outputs below are its own)."
    title, _, rest = parts[0].partition("\n") if parts and parts[0].startswith("# ") else ("", "", "")
    parts[:1 if title else 0] = [part for part in (title, download, rest) if part]
    return "\n\n".join(parts) + "\n", figures


def on_files(files, config):
    """Each notebook becomes a page at its own path (links to ``notebooks/X.ipynb`` reach the
    page), with its figures and a copy of the notebook beside it."""
    from mkdocs.structure.files import File  # here: tests/test_docs.py imports this module at collection

    class NotebookPage(File):
        """A notebook as a page: MkDocs makes pages of Markdown files only."""

        def is_documentation_page(self) -> bool:
            return True

    for file in [f for f in files if f.src_uri.startswith("notebooks/") and f.src_uri.endswith(".ipynb")]:
        stem = PurePosixPath(file.src_uri).stem
        markdown, figures = notebook_markdown(json.loads(Path(file.abs_src_path).read_text(encoding="utf-8")), stem)
        page = NotebookPage(file.src_uri, src_dir=None, dest_dir=config.site_dir,
                             use_directory_urls=config.use_directory_urls)
        page.content_string = markdown
        files.remove(file)
        files.append(page)
        folder = f"notebooks/{stem}"
        files.append(File.generated(config, f"{folder}/{stem}.ipynb", abs_src_path=file.abs_src_path))
        for name, png in figures:
            files.append(File.generated(config, f"{folder}/{name}", content=png))
    return files


def on_page_markdown(markdown, page, config, files):
    return render(markdown, page.file.src_path)
