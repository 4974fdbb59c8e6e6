"""The house (issue 19): the package's own imports and definitions, read from its source.

Counted as ``house.py`` counts them: every import, also inside functions and under TYPE_CHECKING; an import
of a package's ``__init__`` is not an edge (it names the package's public face, not one module).
"""

from __future__ import annotations

import ast
import importlib
import warnings
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lsss_opt"


def _modules() -> dict[str, Path]:
    modules = {}
    for path in PACKAGE.rglob("*.py"):
        name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        modules[name.removesuffix(".__init__")] = path
    return modules


MODULES = _modules()


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    if isinstance(node, ast.ImportFrom):
        base = module.split(".")
        if node.level:
            is_package = MODULES[module].name == "__init__.py"
            base = base[: len(base) - node.level + (1 if is_package else 0)]
            name = ".".join(base + ([node.module] if node.module else []))
        else:
            name = node.module or ""
        candidates = [name] + [f"{name}.{alias.name}" for alias in node.names]
    else:
        candidates = [alias.name for alias in node.names]
    found = set()
    for candidate in candidates:
        while candidate and candidate not in MODULES:
            candidate = candidate.rpartition(".")[0]
        if candidate.startswith("lsss_opt"):
            found.add(candidate)
    return found


def _absolute(module: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")
    base = base[: len(base) - node.level + (1 if MODULES[module].name == "__init__.py" else 0)]
    return ".".join(base + ([node.module] if node.module else []))


def _graph() -> tuple[dict[str, set[str]], list[tuple[int, str]]]:
    edges: dict[str, set[str]] = {name: set() for name in MODULES}
    functions = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import | ast.ImportFrom):
                edges[name] |= {
                    target
                    for target in _targets(name, node)
                    if target != name and MODULES[target].name != "__init__.py"
                }
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                functions.append((node.end_lineno - node.lineno + 1, f"{path.name}:{node.name}"))
    return edges, functions


def _loops(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    loops = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        loops.append(sorted(component))
    return loops


def test_no_import_loop_between_modules():
    edges, _ = _graph()
    assert _loops(edges) == []


def test_no_file_over_500_lines_and_no_function_over_120():
    sizes = {name: len(path.read_text().splitlines()) for name, path in MODULES.items()}
    assert {name: size for name, size in sizes.items() if size > 500} == {}
    _, functions = _graph()
    assert [item for item in functions if item[0] > 120] == []


def test_the_cli_is_one_module_a_subcommand_and_none_imports_the_entry_point():
    from lsss_opt.cli import SUBCOMMANDS

    edges, _ = _graph()
    names = {module.__name__ for module in SUBCOMMANDS}
    assert names == {
        name for name in MODULES if name.startswith("lsss_opt.cli.") and not name.startswith("lsss_opt.cli._")
    }
    assert all("lsss_opt.cli._main" not in edges[name] for name in names | {"lsss_opt.cli._common"})
    assert all(callable(module.add_parser) and callable(module.run) for module in SUBCOMMANDS)


def test_the_package_never_uses_an_old_module_path():
    # An import of a moved path would still work through lsss_opt._moved: every `from X import` of the
    # package's own code must name a module that exists.
    from lsss_opt._moved import MOVED

    assert not set(MOVED) & set(MODULES)
    missing = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("lsss_opt")):
                base = name.split(".")
                if node.level:
                    base = base[: len(base) - node.level + (1 if path.name == "__init__.py" else 0)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module
                if target not in MODULES:
                    missing.append(f"{name}: from {target} import")
    assert missing == []


@pytest.mark.parametrize("old", sorted(importlib.import_module("lsss_opt._moved").MOVED))
def test_an_old_module_path_still_imports_with_a_deprecation_warning(old):
    from lsss_opt._moved import MOVED

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        module = importlib.import_module(old)
    assert module is importlib.import_module(MOVED[old])
    assert any(issubclass(item.category, DeprecationWarning) and MOVED[old] in str(item.message) for item in caught)


def test_no_package_imports_another_packages_private_module():
    # A module may import its own package's private modules and its parents' (lsss_opt's own helpers such as
    # _atomic and _signals are shared); another package's are its business: ask its public face.
    crossings = []
    for name, path in MODULES.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            target = _absolute(name, node)
            if not target.startswith("lsss_opt"):
                continue
            for full in [target] + [
                f"{target}.{alias.name}" for alias in node.names if f"{target}.{alias.name}" in MODULES
            ]:
                parts = full.split(".")
                for depth, part in enumerate(parts[1:], start=1):
                    if part.startswith("_"):
                        owner = ".".join(parts[:depth])
                        if owner != "lsss_opt" and package != owner and not package.startswith(owner + "."):
                            crossings.append(f"{name} -> {full}")
                        break
    assert crossings == []
