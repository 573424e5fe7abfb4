"""An import inside a function is lazy loading, and says why on its line.

Imports belong at the top of their module, where import-linter and a reader see
them. One stays inside a function only to keep a heavy module (scipy, matplotlib,
pandas, dask...) off the paths that do not need it, or for an extra that may be
missing; it carries ``# lazy: WHY`` on its line (a multi-line import: on any of its
lines, or alone on the line above). docs/ARCHITECTURE.md ("Lazy imports") gives
what each of those modules costs. Imports under ``if TYPE_CHECKING:`` never run
and are not counted.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

from conftest import REPO

PACKAGE = REPO / "exolog"

REASON = re.compile(r"#\s*lazy:\s*\S")


def _type_checking(node: ast.AST) -> bool:
    """``if TYPE_CHECKING:`` or ``if typing.TYPE_CHECKING:``."""
    if not isinstance(node, ast.If):
        return False
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _function_imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """The imports that run inside a function (at any depth), not for annotations."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if _type_checking(child):
                visit(ast.Module(body=child.orelse, type_ignores=[]), in_function)
                continue
            if in_function and isinstance(child, (ast.Import, ast.ImportFrom)):
                found.append(child)
            visit(child, in_function or isinstance(child, (ast.FunctionDef,
                                                           ast.AsyncFunctionDef)))

    visit(tree, False)
    return found


def unexplained(source: str) -> list[int]:
    """Line numbers of the function-level imports of ``source`` with no ``# lazy:`` reason."""
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string
    alone = {n for n, line in enumerate(source.splitlines(), 1) if line.lstrip().startswith("#")}
    bad = []
    for node in _function_imports(ast.parse(source)):
        end = node.end_lineno or node.lineno
        lines = list(range(node.lineno, end + 1))
        if end > node.lineno and node.lineno - 1 in alone:
            lines.append(node.lineno - 1)
        if not any(REASON.search(comments.get(n, "")) for n in lines):
            bad.append(node.lineno)
    return bad


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_function_level_import_says_why() -> None:
    problems = []
    for path in _modules():
        rel = path.relative_to(REPO).as_posix()
        source = path.read_text(encoding="utf-8")
        lines = source.splitlines()
        problems += [f"{rel}:{n}: {lines[n - 1].strip()}" for n in unexplained(source)]
    assert not problems, (
        "imports inside functions without a '# lazy: WHY' comment (move each to the top "
        "of its module, or say on its line why it is loaded late):\n" + "\n".join(problems))


def test_the_walk_sees_the_package() -> None:
    # the check above is not vacuous: it reads the package, lazy imports included
    sources = [p.read_text(encoding="utf-8") for p in _modules()]
    assert len(sources) > 50
    assert sum(len(_function_imports(ast.parse(s))) for s in sources) > 50


SYNTHETIC = '''\
from typing import TYPE_CHECKING
import os
if TYPE_CHECKING:
    from pathlib import Path


def f():
    import json
    import csv  # lazy: csv, only this function
    from collections import (  # lazy: a reason on the first line
        OrderedDict, deque)
    # lazy: a reason alone on the line above a multi-line import
    from itertools import (
        chain, islice)
    s = "# lazy: in a string is no reason"; import math
    import re  # lazy:
    if TYPE_CHECKING:
        from decimal import Decimal

    class C:
        def m(self):
            import fractions
    # lazy: the line above a one-line import does not count
    import random
    import heapq  # a comment that is not a reason
    return os, Path, json, csv, OrderedDict, deque, chain, islice, s, math, re, C, random


class Top:
    import string  # a class body at the top runs at import: module level
'''


def test_the_check_fails_on_an_import_without_a_reason() -> None:
    assert unexplained(SYNTHETIC) == [8, 15, 16, 22, 24, 25]
