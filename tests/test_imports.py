"""The package's import graph: no circle, no function-level import that hides one, no private reads.

Every ``import`` and ``from ... import`` of ``src/fosmc`` is read from the source (ast), at
module level and inside functions. The module-level graph must have no cycle; adding the
function-level edges must not create one either (a deferred import is for a heavy optional
dependency or a start-up cost, never to hide a circle); and no module imports a private name
(``_x``) from another fosmc module outside its own package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((SRC / "fosmc").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The fosmc module that ``name`` (a module or a module.attribute) names."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str, path: Path):
    """(target module, imported names, at module level?) of each fosmc import of ``module``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    top = set()
    for node in tree.body:  # module level, including `if TYPE_CHECKING:` and try blocks
        top |= {id(n) for n in ast.walk(node) if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                                        ast.ClassDef))}
    in_type_checking = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            in_type_checking |= {id(n) for n in ast.walk(node)}
    for node in ast.walk(tree):
        if id(node) in in_type_checking:
            continue  # annotations only: never executed
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _resolve(alias.name)
                if target:
                    yield target, [], id(node) in top
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if not base.startswith("fosmc"):
                continue
            for alias in node.names:
                full = f"{base}.{alias.name}"
                target = full if full in MODULES else _resolve(base)
                if target:
                    yield target, ([] if full in MODULES else [alias.name]), id(node) in top


EDGES = {m: list(_imports(m, p)) for m, p in MODULES.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state, stack = {}, []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _graph(include_deferred: bool) -> dict[str, set[str]]:
    graph = {}
    for module, edges in EDGES.items():
        targets = set()
        for target, _, top in edges:
            if target == module or (not top and not include_deferred):
                continue
            if module.startswith(target + "."):
                continue  # a submodule importing its own package's __init__ (which imports it) is Python's normal order
            targets.add(target)
        graph[module] = targets
    return graph


def test_the_module_graph_is_found():
    assert len(MODULES) > 80 and "fosmc.config.schema" in MODULES
    assert any(t == "fosmc.config.rules" for t, _, top in EDGES["fosmc.config.schema"] if top)


def test_no_import_circle_at_module_level():
    cycle = _cycle(_graph(include_deferred=False))
    assert cycle is None, " -> ".join(cycle)


def test_no_function_level_import_hides_a_circle():
    cycle = _cycle(_graph(include_deferred=True))
    assert cycle is None, "a deferred import closes the circle " + " -> ".join(cycle)


def _package(module: str) -> str:
    return module.rpartition(".")[0] if not MODULES[module].name == "__init__.py" else module


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_private_name_imported_from_another_package(module):
    bad = [f"{target}.{name}" for target, names, _ in EDGES[module] for name in names
           if name.startswith("_") and not name.startswith("__") and _package(target) != _package(module)
           and not _package(target).startswith(_package(module) + ".")]
    assert not bad, f"{module} imports private names {bad}"


def test_the_checks_can_fail():
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
