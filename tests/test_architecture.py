"""The package's import structure, read from the source with `ast` (nothing is imported):

- no import cycle between modules, nor between sibling packages at any level (a cycle hidden
  behind a function-level import is still a cycle: those imports count too);
- no module imports another module's private (`_name`) names;
- the statistics (`stats`) import nothing else of the package;
- the ground-floor `errors` module is imported at the top, never inside a function.

The checkers are tested on a small made-up package first, so each test can fail.
import-linter (`lint-imports`, contracts in pyproject.toml) checks the layers themselves.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import evo0_eval

PACKAGE = "evo0_eval"
ROOT = Path(evo0_eval.__file__).resolve().parent

# Sibling-package cycles that are known and owned elsewhere, each with its reason. A fixed
# one must leave this list (the test says so), so the list only ever shrinks.
KNOWN_PACKAGE_CYCLES: dict[frozenset[str], str] = {}


def _modules(root: Path, package: str) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's __init__)."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = [package, *path.relative_to(root).with_suffix("").parts]
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def _imports(
    tree: ast.AST, module: str, is_pkg: bool
) -> Iterator[tuple[ast.stmt, str, str | None]]:
    """(statement, imported module, imported name or None) for every import in the tree,
    at any depth (function bodies and `if TYPE_CHECKING:` included), relative ones resolved."""
    here = module if is_pkg else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                base = ".".join([*parts, base] if base else parts)
            for alias in node.names:
                yield node, base, alias.name


def _resolve(name: str, modules: dict) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """module -> the package's modules it imports (from X import Y counts X.Y when Y is a
    module, else X)."""
    modules = _modules(root, package)
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, (path, is_pkg) in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for _, target, name in _imports(tree, module, is_pkg):
            if target != package and not target.startswith(package + "."):
                continue
            full = f"{target}.{name}" if name else target
            hit = full if full in modules else _resolve(target, modules)
            if hit is not None and hit != module:
                graph[module].add(hit)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return sorted(found)


def sibling_graphs(graph: dict[str, set[str]]) -> dict[str, dict[str, set[str]]]:
    """Per package P: P's direct children (subpackages and modules), each squashed with
    everything below it, and which child imports which."""
    out: dict[str, dict[str, set[str]]] = {}

    def child_of(parent: str, module: str) -> str | None:
        if not module.startswith(parent + "."):
            return None
        return parent + "." + module[len(parent) + 1 :].split(".")[0]

    parents = {m.rpartition(".")[0] for m in graph if "." in m}
    for parent in parents:
        edges: dict[str, set[str]] = {}
        for source, targets in graph.items():
            a = child_of(parent, source)
            if a is None:
                continue
            edges.setdefault(a, set())
            for target in targets:
                b = child_of(parent, target)
                if b is not None and b != a:
                    edges[a].add(b)
        out[parent] = edges
    return out


def package_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    return sorted(c for edges in sibling_graphs(graph).values() for c in cycles(edges))


def private_imports(root: Path, package: str) -> list[str]:
    """`from X import _name` and `X._name` where X is another module of the package."""
    modules = _modules(root, package)
    found = []
    for module, (path, is_pkg) in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        bound: dict[str, str] = {}  # local name -> module of the package it stands for
        for node, target, name in _imports(tree, module, is_pkg):
            if target != package and not target.startswith(package + "."):
                continue
            where = f"{path.relative_to(root.parent)}:{node.lineno}"
            if name is None:  # import a.b (binds a) or import a.b as x (binds x to a.b)
                alias = next(a for a in node.names if a.name == target)
                bound[alias.asname or package] = target if alias.asname else package
                continue
            alias = next(a for a in node.names if a.name == name)
            if name.startswith("_") and not name.startswith("__"):
                if _resolve(target, modules) != module:
                    found.append(f"{where}: from {target} import {name}")
            elif f"{target}.{name}" in modules:
                bound[alias.asname or name] = f"{target}.{name}"
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                dotted = ast.unparse(node.value)
                head = dotted.split(".")[0]
                if head in bound and _resolve(
                    dotted.replace(head, bound[head], 1), modules
                ) not in (None, module):
                    found.append(
                        f"{path.relative_to(root.parent)}:{node.lineno}: {dotted}.{node.attr}"
                    )
    return sorted(set(found))


def lazy_imports_of(root: Path, package: str, wanted: str) -> list[str]:
    """Function-level imports of module `wanted`."""
    found = []
    for module, (path, is_pkg) in _modules(root, package).items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node, target, name in _imports(fn, module, is_pkg):
                if target == wanted or (name and f"{target}.{name}" == wanted):
                    found.append(f"{path.relative_to(root.parent)}:{node.lineno}")
    return sorted(set(found))


# --- the checkers on a made-up package: each can fail -----------------------------------


def _toy(tmp_path: Path) -> Path:
    pkg = tmp_path / "toy"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "other").mkdir()
    files = {
        "__init__.py": "",
        "a.py": "from toy import b\n",
        "b.py": "def f():\n    from toy.a import thing\n",  # a <-> b behind a function
        "c.py": "from . import d\nimport toy.d as dd\nx = dd._hidden\n",
        "d.py": "_hidden = 1\nfrom toy.e import _secret\n",
        "e.py": "_secret = 2\nfrom toy import errors\ndef g():\n    from toy.errors import E\n",
        "errors.py": "class E(Exception): ...\n",
        "sub/__init__.py": "",
        "sub/x.py": "def h():\n    from toy.other import y\n",
        "other/__init__.py": "",
        "other/y.py": "from ..sub import x\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    return pkg


def test_the_checkers_find_what_they_look_for(tmp_path):
    pkg = _toy(tmp_path)
    graph = import_graph(pkg, "toy")
    assert cycles(graph) == [["toy.a", "toy.b"], ["toy.other.y", "toy.sub.x"]]
    assert ["toy.other", "toy.sub"] in package_cycles(graph)
    assert private_imports(pkg, "toy") == [
        "toy/c.py:3: dd._hidden",
        "toy/d.py:2: from toy.e import _secret",
    ]
    assert lazy_imports_of(pkg, "toy", "toy.errors") == ["toy/e.py:4"]


# --- the package --------------------------------------------------------------------------


def test_no_module_import_cycle():
    found = cycles(import_graph(ROOT, PACKAGE))
    assert found == [], (
        "modules import each other (function-level imports count): "
        "move the shared code to where it belongs: " + repr(found)
    )


def test_no_package_import_cycle():
    found = {frozenset(c) for c in package_cycles(import_graph(ROOT, PACKAGE))}
    new = sorted(sorted(c) for c in found - set(KNOWN_PACKAGE_CYCLES))
    assert new == [], f"sibling packages/modules import each other: {new}"
    fixed = [sorted(c) for c in set(KNOWN_PACKAGE_CYCLES) - found]
    assert fixed == [], f"fixed, so remove from KNOWN_PACKAGE_CYCLES: {fixed}"


def test_no_private_name_imported_across_modules():
    found = private_imports(ROOT, PACKAGE)
    assert found == [], (
        "another module's _private name is used; make it public or move "
        "the code: " + "; ".join(found)
    )


STATISTICS = ("evo0_eval.stats",)


def test_statistics_import_nothing_else_of_the_package():
    def inside(module: str) -> bool:
        return any(module == s or module.startswith(s + ".") for s in STATISTICS)

    graph = import_graph(ROOT, PACKAGE)
    found = sorted(
        f"{a} -> {b}" for a, targets in graph.items() if inside(a) for b in targets if not inside(b)
    )
    assert found == [], "the statistics import the rest of the package: " + ", ".join(found)


def test_errors_is_imported_at_the_top():
    found = lazy_imports_of(ROOT, PACKAGE, "evo0_eval.errors")
    assert found == [], (
        "evo0_eval.errors has no imports of its own: import it at the top, "
        "not in a function: " + ", ".join(found)
    )
