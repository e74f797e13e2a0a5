"""The package's shape: no import cycles, small modules, public imports only for plugins.

These walk the source with :mod:`ast`, so they see deferred (function-level) imports too: a cycle
broken by importing inside a function is still a cycle.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"kinid": ROOT / "kinid", "kinid_plugins": ROOT / "plugins"}
MAX_MODULE_LINES = 400
"""The issue's "no module over ~400 lines"."""


@dataclass
class Module:
    name: str
    path: Path
    is_package: bool
    imports: set[str] = field(default_factory=set)  # kinid modules it imports, at any depth
    imports_root: bool = False  # ``import kinid`` / ``from kinid import x`` (x not a module)
    imported_names: list[tuple[str, str, int]] = field(default_factory=list)  # (module, name, line)


def _module_name(package: str, base: Path, path: Path) -> tuple[str, bool]:
    parts = [package, *path.relative_to(base).with_suffix("").parts]
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _discover() -> dict[str, Module]:
    modules = {}
    for package, base in PACKAGES.items():
        for path in sorted(base.rglob("*.py")):
            name, is_package = _module_name(package, base, path)
            modules[name] = Module(name, path, is_package)
    for module in modules.values():
        _read_imports(module, modules)
    return modules


def _is_type_checking(node: ast.If) -> bool:
    return "TYPE_CHECKING" in ast.unparse(node.test)


def _read_imports(module: Module, modules: dict[str, Module]) -> None:
    tree = ast.parse(module.path.read_text(), filename=str(module.path))
    package = module.name if module.is_package else module.name.rpartition(".")[0]

    def visit(nodes) -> None:
        for node in nodes:
            if isinstance(node, ast.If) and _is_type_checking(node):
                visit(node.orelse)
                continue
            if isinstance(node, ast.Import):
                for alias in node.names:
                    _add(alias.name, None, node.lineno)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                for alias in node.names:
                    _add(source, alias.name, node.lineno)
            for child in ast.iter_child_nodes(node):
                if not isinstance(child, ast.expr):
                    visit([child])

    def _add(source: str, name: str | None, line: int) -> None:
        if name is not None and f"{source}.{name}" in modules:
            target = f"{source}.{name}"
        else:
            target = source
            while target and target not in modules and "." in target:
                target = target.rpartition(".")[0]
            if target not in modules:
                return
            if name is not None:
                module.imported_names.append((target, name, line))
        if target in PACKAGES:
            module.imports_root = True
            return
        # importing a.b.c runs a.b's __init__ first (every module runs the root's: not counted)
        parts = target.split(".")
        for depth in range(2, len(parts) + 1):
            ancestor = ".".join(parts[:depth])
            if ancestor in modules and ancestor != module.name:
                module.imports.add(ancestor)

    visit(tree.body)


MODULES = _discover()


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_in_kinid():
    # the package root re-exports the public API, so edges into it are the plugins' business;
    # inside kinid nothing may import the root (it would import everything back)
    graph = {name: set(module.imports) for name, module in MODULES.items()}
    graph = {name: {t for t in targets if t in graph} for name, targets in graph.items()}
    assert _cycles(graph) == []


def test_no_kinid_module_imports_the_package_root():
    offenders = [
        name
        for name, module in MODULES.items()
        if name.startswith("kinid.") and module.imports_root
    ]
    assert offenders == []


def test_subpackage_inits_hold_only_a_docstring():
    # an __init__ that imports its submodules would put every sibling into each import's cycle
    for name, module in MODULES.items():
        if not module.is_package or name in ("kinid",):
            continue
        tree = ast.parse(module.path.read_text())
        body = [node for node in tree.body if not isinstance(node, ast.Expr)]
        assert body == [], f"{module.path.relative_to(ROOT)} does more than hold a docstring"


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_module_size(name):
    lines = len(MODULES[name].path.read_text().splitlines())
    assert lines <= MAX_MODULE_LINES, f"{name} has {lines} lines (limit {MAX_MODULE_LINES})"


def test_pyproject_lists_every_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    present = {name for name, module in MODULES.items() if module.is_package}
    assert listed == present


def _public_names(module: str) -> set[str] | None:
    """``__all__`` of a kinid module (None when it has none)."""
    tree = ast.parse(MODULES[module].path.read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                return set(ast.literal_eval(node.value))
    return None


def _plugin_imports() -> list[tuple[str, str, str, int]]:
    """(plugin file, kinid module, name, line) of every ``from kinid... import name`` in plugins."""
    sources = [m for n, m in MODULES.items() if n.startswith("kinid_plugins")]
    extra = [
        path
        for folder in sorted(ROOT.glob("tests/*plugin_pkg"))
        for path in sorted(folder.rglob("*.py"))
    ]
    out = []
    for path in [m.path for m in sources] + extra:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and not node.level and node.module:
                if node.module == "kinid" or node.module.startswith("kinid."):
                    for alias in node.names:
                        where = str(path.relative_to(ROOT))
                        out.append((where, node.module, alias.name, node.lineno))
    return out


def test_plugins_import_only_public_names():
    problems = []
    for where, module, name, line in _plugin_imports():
        if module not in MODULES:
            problems.append(f"{where}:{line}: no module {module}")
            continue
        public = _public_names(module)
        if name.startswith("_") or public is None or name not in public:
            problems.append(f"{where}:{line}: {module}.{name} is not public (not in __all__)")
    assert problems == []


def test_public_modules_document_what_they_export():
    missing = []
    for name, module in MODULES.items():
        if not name.startswith("kinid"):
            continue
        tree = ast.parse(module.path.read_text())
        if ast.get_docstring(tree) is None:
            missing.append(name)
    assert missing == []
