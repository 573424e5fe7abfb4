"""No circle of imports anywhere in the package, module by module.

import-linter (``lint-imports`` in CI, ``pyproject.toml [tool.importlinter]``) holds
the layers and forbids a circle between the sibling modules of each package. A circle
through a package's ``__init__`` and one of its own modules is no sibling circle, so
this test looks at every module: the strongly connected components of the import
graph (grimp's, the graph import-linter reads) must all be single modules.
"""

from __future__ import annotations

import grimp
import pytest


def circles(graph: grimp.ImportGraph) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected components of two or
    more modules (Tarjan's algorithm, iterative)."""
    adj = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    for root in sorted(adj):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            if i < len(adj[v]):
                work.append((v, i + 1))
                w = adj[v][i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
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
            if work:  # hand the low link back to the caller
                u = work[-1][0]
                low[u] = min(low[u], low[v])
    return out


@pytest.fixture
def graph() -> grimp.ImportGraph:
    # the annotations' imports (under TYPE_CHECKING) never run: as import-linter is set;
    # no cache (a few hundredths of a second), so no test sees another's edges
    return grimp.build_graph("exolog", exclude_type_checking_imports=True, cache_dir=None)


def test_no_module_imports_itself_around_a_circle(graph):
    assert len(graph.modules) > 80  # the whole package was read
    assert circles(graph) == []


def test_a_circle_through_a_package_init_is_found(graph):
    # the kind the sibling check cannot see: a package's __init__ and its own module
    graph.add_import(importer="exolog.io", imported="exolog.io.session")
    graph.add_import(importer="exolog.io.session", imported="exolog.io")
    found = circles(graph)
    assert any({"exolog.io", "exolog.io.session"} <= set(c) for c in found), found


def test_a_longer_circle_is_one_component():
    g = grimp.ImportGraph()
    for m in ("p", "p.a", "p.b", "p.c", "p.d"):
        g.add_module(m)
    for a, b in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")):
        g.add_import(importer=a, imported=b)
    assert circles(g) == [["p.a", "p.b", "p.c"]]
