"""The package's import graph has no cycle: a module imports only modules below it
(README.md, "Layout"). Every import counts, also one inside a function."""

from __future__ import annotations

import ast

from helpers import REPO

PACKAGE = REPO / "photoshell_cli"


def modules() -> dict[str, ast.Module]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = (path, ast.parse(path.read_text()))
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (``from . import x`` imports module ``x``)."""
    mods = modules()
    graph = {}
    for name, (path, tree) in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in mods]
                found = subs if len(subs) == len(node.names) else [base, *subs]
            elif isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            else:
                continue
            deps |= {f for f in found if f in mods and f != name}
        graph[name] = deps
    return graph


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its modules in order, the first repeated), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(v):
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return path[path.index(w):] + [w]
            if w not in state and (found := visit(w)):
                return found
        state[v] = 2
        path.pop()
        return None

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return None


def test_the_cycle_finder_finds_one():
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_no_module_of_the_package_imports_itself_back():
    graph = import_graph()
    assert "photoshell_cli.output.reader" in graph["photoshell_cli.render.folder"]  # the graph is seen
    assert cycle(graph) is None, " -> ".join(cycle(graph))


def test_the_series_writer_takes_the_layout_from_the_layout():
    graph = import_graph()
    for writer in ("photoshell_cli.output.run_folder", "photoshell_cli.output.xdmf"):
        assert "photoshell_cli.output.layout" in graph[writer]
    # the run folder opens its series; the series knows no run folder
    assert "photoshell_cli.output.run_folder" not in graph["photoshell_cli.output.xdmf"]
    assert not {"photoshell_cli.output.run_folder", "photoshell_cli.output.xdmf"} & \
        graph["photoshell_cli.output.reader"]
