"""The layout's rules hold (README, "Layout"): each wing imports only from itself and the wings
below it, there is no import cycle, and the core, drivers and emulators are ROS-free.

The contracts are `.importlinter` at the repository's top; import-linter (grimp's import graph)
checks them as `lint-imports` does.
"""

from __future__ import annotations

from pathlib import Path

import grimp
from importlinter.cli import lint_imports

REPO = Path(__file__).resolve().parent.parent


def test_import_contracts_are_kept():
    # lint_imports returns the CLI's exit code: 0 when every contract is kept, and prints
    # each broken one with the import chain that breaks it.
    assert lint_imports(config_filename=str(REPO / ".importlinter"), no_cache=True) == 0


def _cycles(graph: grimp.ImportGraph, modules: set[str]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in sorted(modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root) & modules)))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(
                        graph.find_modules_directly_imported_by(w) & modules))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_module_import_cycle():
    # Deferred imports (inside functions) count too: grimp reads every import statement, so
    # a cycle cannot hide behind one. (The layers contract sees cycles between wings only.)
    graph = grimp.build_graph("rlg_sim", "rlg_nodes")
    modules = {m for m in graph.modules if m.split(".")[0] in ("rlg_sim", "rlg_nodes")}
    assert _cycles(graph, modules) == []


def test_cycle_finder_finds_a_cycle():
    # The check above can fail: a graph with a -> b -> c -> a has one cycle of three.
    graph = grimp.ImportGraph()
    for a, b in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")):
        graph.add_import(importer=a, imported=b)
    assert _cycles(graph, set(graph.modules)) == [["p.a", "p.b", "p.c"]]
