"""MkDocs hooks of the rotorjax site (`hooks:` in mkdocs.yml).

- The notebooks of `notebooks/` become the *Examples* pages, executed in a scratch folder
  (a failing cell fails the build) and kept in the temporary folder, so that a rebuild runs
  a notebook again only when it or the package's code has changed.
  `ROTORJAX_DOCS_NOTEBOOKS=DIR` renders the already executed copies in DIR instead (the
  test suite executes them once for both its notebook tests and the site);
  `ROTORJAX_DOCS_EXECUTE=0` renders them unexecuted, for a quick `mkdocs serve`.
- REPRODUCTION.md, BENCHMARKS.md and the figures of `studies/figures/` are pages and files
  of the site at the same relative paths as in the repository, so their links hold.
- `cli.md` gets the reference of every subcommand, generated from `rotorjax`'s argparse
  parser, so that it cannot drift from the command line.
- Inline code that is exactly a public name (`simulate`, `rj.simulate`,
  `rotorjax.simulate`) links to its entry in the API reference.
"""

import argparse
import hashlib
import os
import re
import shutil
import tempfile
from pathlib import Path

from mkdocs.plugins import CombinedEvent, event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent
PAGES_FROM_ROOT = {"reproduction.md": "REPRODUCTION.md", "benchmarks.md": "BENCHMARKS.md"}
CLI_MARKER = "<!-- rotorjax-cli-reference -->"
_SCRATCH = []  # this build's scratch folders, removed after it
_API_ENTRY = re.compile(r"^::: (rotorjax(?:\.equations)?\.(\w+))\s*$", re.MULTILINE)


def _executed_notebooks(scratch: Path) -> dict[str, Path]:
    """Each notebook's name to the path of the copy the site renders."""
    sources = sorted((ROOT / "notebooks").glob("*.ipynb"))
    given = os.environ.get("ROTORJAX_DOCS_NOTEBOOKS")
    if given:
        copies = {p.name: Path(given) / p.name for p in sources}
        missing = [str(p) for p in copies.values() if not p.is_file()]
        if missing:
            raise FileNotFoundError(f"ROTORJAX_DOCS_NOTEBOOKS: no executed copy {missing}")
        return copies
    if os.environ.get("ROTORJAX_DOCS_EXECUTE", "1") == "0":
        return {p.name: p for p in sources}
    import nbformat
    from nbclient import NotebookClient

    cache = Path(tempfile.gettempdir()) / "rotorjax-docs-notebooks"
    cache.mkdir(exist_ok=True)
    copies = {}
    for source in sources:
        copies[source.name] = cache / f"{_notebook_key(source)}.ipynb"
        if copies[source.name].is_file():  # executed before, with this code
            continue
        notebook = nbformat.read(source, as_version=4)
        workdir = scratch / source.stem
        workdir.mkdir(parents=True, exist_ok=True)
        NotebookClient(notebook, timeout=600, kernel_name="python3",
                       resources={"metadata": {"path": str(workdir)}}).execute()  # fmt: skip
        nbformat.write(notebook, scratch / source.name)
        os.replace(scratch / source.name, copies[source.name])  # whole, or not at all
    return copies


def _notebook_key(source: Path) -> str:
    """A digest of the notebook and of the package's code: a rebuild (`mkdocs serve`) runs
    a notebook again only if either changed."""
    digest = hashlib.sha256(source.read_bytes())
    for path in sorted((ROOT / "rotorjax").rglob("*.py")):
        digest.update(path.read_bytes())
    return f"{source.stem}-{digest.hexdigest()[:16]}"


@event_priority(100)  # before mkdocs-jupyter turns the notebooks into pages
def _add_files(files, config):
    scratch = Path(tempfile.mkdtemp(prefix="rotorjax-docs-"))
    _SCRATCH.append(scratch)
    for name, path in _executed_notebooks(scratch).items():
        files.append(File.generated(config, f"examples/{name}", abs_src_path=str(path)))
    for page, source in PAGES_FROM_ROOT.items():
        files.append(File.generated(config, page, content=(ROOT / source).read_text()))
    for figure in sorted((ROOT / "studies" / "figures").glob("*.png")):
        files.append(
            File.generated(config, f"studies/figures/{figure.name}", abs_src_path=str(figure))
        )
    return files


@event_priority(-100)  # after mkdocs-jupyter has wrapped them
def _restore_notebook_paths(files, config):
    """mkdocs-jupyter wraps each notebook in a `NotebookFile` that loses the source path of
    a generated file (mkdocs 1.6 keeps it on the instance): give it back."""
    for file in files:
        inner = getattr(file, "file", None)
        if file.src_uri.startswith("examples/") and inner is not None:
            file.abs_src_path = inner.abs_src_path
    return files


on_files = CombinedEvent(_add_files, _restore_notebook_paths)


def on_post_build(config):
    while _SCRATCH:
        shutil.rmtree(_SCRATCH.pop(), ignore_errors=True)


def _option_row(action: argparse.Action) -> str:
    names = ", ".join(f"`{o}`" for o in action.option_strings) or f"`{action.dest}`"
    if action.choices:
        names += " {" + ", ".join(str(c) for c in action.choices) + "}"
    default = action.default
    shown = "" if default in (None, False, argparse.SUPPRESS) or action.required else default
    required = " (required)" if action.required else ""
    text = (action.help or "").replace("|", "\\|") + required
    return f"| {names} | {'' if shown == '' else f'`{shown}`'} | {text} |"


def _options_table(parser: argparse.ArgumentParser) -> list[str]:
    rows = [_option_row(a) for a in parser._actions  # argparse keeps its actions here
            if not isinstance(a, argparse._HelpAction | argparse._SubParsersAction)]  # fmt: skip
    if not rows:
        return []
    return ["| option | default | what |", "|---|---|---|", *rows, ""]


def cli_reference() -> str:
    """Markdown for `rotorjax` and each of its subcommands, from the argparse parser."""
    from rotorjax._cli import build_parser

    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {choice.dest: choice.help for choice in commands._choices_actions}
    lines = ["## `rotorjax`", "", parser.description or "", "", parser.epilog or "", ""]
    lines += ["Options before the subcommand:", "", *_options_table(parser)]
    lines += ["| subcommand | what |", "|---|---|"]
    lines += [f"| [`{n}`](#rotorjax-{n}) | {helps.get(n, '')} |" for n in commands.choices]
    columns = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "88"  # argparse wraps usage to the terminal's width: fix it
    try:
        usages = {name: p.format_usage() for name, p in commands.choices.items()}
    finally:
        if columns is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = columns
    for name, subparser in commands.choices.items():
        usage = usages[name].strip().replace("\n       ", "\n")
        usage = usage.removeprefix("usage: ")
        lines += ["", f"## `rotorjax {name}` {{ #rotorjax-{name} }}", "", helps.get(name, ""), ""]
        lines += ["```text", usage, "```", "", *_options_table(subparser)]
    return "\n".join(lines) + "\n"


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri == "cli.md":
        if CLI_MARKER not in markdown:
            raise ValueError(f"cli.md has lost its marker {CLI_MARKER}")
        return markdown.replace(CLI_MARKER, cli_reference())
    return markdown


def api_entries(docs_dir: Path) -> dict[str, tuple[str, str]]:
    """Each name documented under api/ to (page, anchor): `simulate` to
    ("api/solve.md", "rotorjax.simulate"), `equations.normal_force` likewise."""
    entries = {}
    for page in sorted((docs_dir / "api").glob("*.md")):
        for anchor, name in _API_ENTRY.findall(page.read_text()):
            key = anchor.removeprefix("rotorjax.")
            entries[key] = (f"api/{page.name}", anchor)
            entries.setdefault(name, (f"api/{page.name}", anchor))
    return entries


_SKIP = re.compile(r"(<(a|h[1-6]|pre|code)\b[^>]*>.*?</\2>)", re.DOTALL)
_INLINE = re.compile(r"<code>(?:rj\.|rotorjax\.)?([\w.]+)</code>")


def on_page_content(html, page, config, files):
    entries = api_entries(Path(config["docs_dir"]))

    def link(match):
        entry = entries.get(match.group(1))
        if entry is None:
            return match.group(0)
        target = files.get_file_from_path(entry[0])
        url = target.url_relative_to(page.file)
        return f'<a href="{url}#{entry[1]}">{match.group(0)}</a>'

    pieces = _SKIP.split(html)
    # re.split keeps both groups: a piece, then (skipped element, its tag name), repeated.
    out = []
    for index, piece in enumerate(pieces):
        kind = index % 3
        if kind == 0:
            out.append(piece)
        elif kind == 1:
            out.append(_INLINE.sub(link, piece) if piece.startswith("<code") else piece)
    return "".join(out)
