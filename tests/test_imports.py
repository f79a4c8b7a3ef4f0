"""The import graph of motionopt has no cycle, lazy (function-level) imports included.

Every ``import`` and ``from … import`` statement anywhere in a module's syntax tree counts,
except under ``if TYPE_CHECKING:`` (never executed; annotations only).
Importing ``motionopt.a.b`` also runs the package ``motionopt.a`` first, so that package is
an edge too (except from inside it, and except the root package, the facade that imports
everything and that nothing inside imports back but for names like ``__version__``).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "motionopt"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except the bodies of ``if TYPE_CHECKING:``."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            test = child.test if isinstance(child, ast.If) else None
            if test is not None and ast.unparse(test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
                todo.extend(child.orelse)
                continue
            todo.append(child)


def import_graph(root: Path) -> dict[str, set[str]]:
    """module → the package-internal modules it imports (anywhere in its body)."""
    files = {module_name(p, root): p for p in root.rglob("*.py")}
    packages = {module_name(p, root) for p in root.rglob("__init__.py")}
    top = root.name
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if name in packages else name.rpartition(".")[0]
        targets: set[str] = set()
        for node in _runtime_nodes(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                for a in node.names:
                    sub = f"{mod}.{a.name}"
                    targets.add(sub if sub in files else mod)
        edges = set()
        for t in targets:
            if t not in files:
                continue
            edges.add(t)
            parts = t.split(".")
            for k in range(2, len(parts)):  # parent packages run first (not the root)
                parent = ".".join(parts[:k])
                if not (name == parent or name.startswith(parent + ".")):
                    edges.add(parent)
        edges.discard(name)
        graph[name] = edges
        assert name.split(".")[0] == top
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first = last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def test_motionopt_has_no_import_cycle():
    graph = import_graph(ROOT)
    assert len(graph) > 20 and "motionopt.solvers.result" in graph
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " → ".join(cycle)


def test_a_lazy_import_closing_a_cycle_is_found(tmp_path):
    """The walk sees function-level imports and relative imports of sub-packages."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from .low import f\n")
    (pkg / "sub" / "low.py").write_text("def f():\n    from ..high import g\n    return g\n")
    (pkg / "high.py").write_text("from .sub import low\n\ndef g():\n    return 1\n")
    cycle = find_cycle(import_graph(pkg))
    assert cycle is not None and "pkg.high" in cycle and "pkg.sub.low" in cycle
    (pkg / "sub" / "low.py").write_text("def f():\n    return 1\n")
    assert find_cycle(import_graph(pkg)) is None


# Modules allowed over the limit for now (none); an entry that is no longer needed fails the test
# so the list shrinks.
OVER_LIMIT_FOR_NOW: set[str] = set()
MAX_LINES = 400


def test_no_module_over_400_lines():
    lengths = {str(p.relative_to(ROOT)): len(p.read_text().splitlines()) for p in ROOT.rglob("*.py")}
    over = {name for name, n in lengths.items() if n > MAX_LINES}
    assert over <= OVER_LIMIT_FOR_NOW, {name: lengths[name] for name in over - OVER_LIMIT_FOR_NOW}
    stale = OVER_LIMIT_FOR_NOW - over
    assert not stale, f"now within {MAX_LINES} lines, remove from OVER_LIMIT_FOR_NOW: {sorted(stale)}"
