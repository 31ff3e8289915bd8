"""rlg's Sphinx extension: the reference pages generated from the code's own tables.

- ``{rlg-params}`` (option ``:section:``) draws the parameter table of one section of the
  parameter file from rlg_sim.params.param_table (MODEL, NODE_MODEL, SIM_PLANT_NODE) and
  rlg_nodes.ros.node_params (NODES, EXECUTOR): key, default, range, dynamic, description.
- ``{rlg-topics}`` draws the topic contract from rlg_nodes.ros.topics.TOPICS.
- At builder-inited, one page per module of rlg_sim and rlg_nodes is written to
  reference/api/ (an automodule each), and reference/api/index.md lists them.
- autodoc-process-docstring renders every docstring as preformatted text: the docstrings are
  free-form prose, not reStructuredText, and are shown as written.

Table cells are docutils text nodes, never parsed as markup, so no description needs escaping.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import Directive, directives

PACKAGES = ("rlg_sim", "rlg_nodes")
API_DIR = Path("reference") / "api"


def _text(value: str, literal: bool = False) -> nodes.paragraph:
    para = nodes.paragraph()
    para += nodes.literal(value, value) if literal else nodes.Text(value)
    return para


def _table(header: list[str], rows: list[list[tuple[str, bool]]],
           widths: list[int]) -> nodes.table:
    table = nodes.table()
    group = nodes.tgroup(cols=len(header))
    table += group
    for width in widths:
        group += nodes.colspec(colwidth=width)
    head = nodes.thead()
    group += head
    row = nodes.row()
    for title in header:
        entry = nodes.entry()
        entry += _text(title)
        row += entry
    head += row
    body = nodes.tbody()
    group += body
    for cells in rows:
        row = nodes.row()
        for value, literal in cells:
            entry = nodes.entry()
            entry += _text(value, literal)
            row += entry
        body += row
    return table


def _default(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_default(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value) if value == "" else value
    return str(value)


def param_defs() -> list[Any]:
    """Every ParamDef of the parameter file, in table order: the model's, sim_plant's own,
    the nodes', the executor."""
    from rlg_nodes.ros.node_params import EXECUTOR, NODES
    from rlg_sim.params.param_table import MODEL, NODE_MODEL, SIM_PLANT_NODE

    return [*MODEL.values(), *NODE_MODEL.values(), *SIM_PLANT_NODE.values(), *NODES.values(),
            EXECUTOR]


def param_sections() -> list[str]:
    out: list[str] = []
    for d in param_defs():
        if d.section not in out:
            out.append(d.section)
    return out


class ParamsDirective(Directive):
    """The parameter table of one section (``:section: /**``, ``sim_plant``, a node)."""

    option_spec = {"section": directives.unchanged_required}

    def run(self) -> list[nodes.Node]:
        section = self.options["section"]
        defs = [d for d in param_defs() if d.section == section]
        if not defs:
            raise self.error(f"rlg-params: no parameters in section {section!r}; the "
                             f"sections are {', '.join(param_sections())}")
        rows = []
        for d in defs:
            description = d.description
            if d.readers:
                description += f" (declared by sim_plant and {', '.join(d.readers)})"
            rows.append([(d.key, True), (_default(d.default), True), (d.allowed(), False),
                         ("dynamic" if d.dynamic else "read-only", False),
                         (description, False)])
        return [_table(["key", "default", "range", "dynamic", "description"], rows,
                       [20, 10, 20, 8, 42])]


class TopicsDirective(Directive):
    """The topic contract, from rlg_nodes.ros.topics.TOPICS."""

    def run(self) -> list[nodes.Node]:
        from rlg_nodes.ros.topics import TOPICS

        rows = [[(t.name, True), (t.type, True), (", ".join(t.publishers), False),
                 (", ".join(t.subscribers), False), (t.qos, False), (t.carries, False)]
                for t in TOPICS]
        return [_table(["topic", "type", "published by", "subscribed by", "QoS", "carries"],
                       rows, [14, 16, 14, 16, 12, 28])]


def modules() -> list[str]:
    """Every module of rlg_sim and rlg_nodes, packages included, sorted."""
    out = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        out.append(name)
        out += [m.name for m in pkgutil.walk_packages(pkg.__path__, name + ".")]
    return sorted(out)


def _write(path: Path, text: str) -> None:
    """Writes only a changed page, so an unchanged module is not rebuilt."""
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def write_api_pages(app: Any) -> None:
    out = Path(app.srcdir) / API_DIR
    names = modules()
    lines = ["# API", "", "One page per module, from its docstrings (shown as written).", "",
             "```{toctree}", ":maxdepth: 1", ""]
    for name in names:
        lines.append(name)
        # eval-rst: autodoc's output is reStructuredText, which a MyST directive would read
        # as Markdown. ignore-module-all: a package's re-exports (rlg_sim's load_params,
        # Params, ConfigError) are documented once, in the module that defines them.
        _write(out / f"{name}.md", f"# `{name}`\n\n```{{eval-rst}}\n.. automodule:: {name}\n"
               "   :ignore-module-all:\n```\n")
    lines += ["```", ""]
    _write(out / "index.md", "\n".join(lines))
    for stale in out.glob("*.md"):
        if stale.stem not in names and stale.name != "index.md":
            stale.unlink()


def preformatted_docstring(app: Any, what: str, name: str, obj: Any, options: Any,
                           lines: list[str]) -> None:
    """Shows a docstring as written: a literal block, never parsed as reStructuredText."""
    if not any(line.strip() for line in lines):
        lines[:] = []
        return
    body = ["    " + line if line.strip() else "" for line in lines]
    lines[:] = ["::", "", *body, ""]


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("rlg-params", ParamsDirective)
    app.add_directive("rlg-topics", TopicsDirective)
    app.connect("builder-inited", write_api_pages)
    app.connect("autodoc-process-docstring", preformatted_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
