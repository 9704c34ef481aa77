"""The package's seams, read from its source with ``ast`` (issue 13).

- no import cycle between the package's modules (lazy imports inside
  functions count: a cycle hidden in a function is still a cycle);
- no module reaches into another module's private names: ``from x import _y``
  is refused everywhere, ``obj._y`` on an object that is not ``self`` or
  ``cls`` is refused, and a private module ``a.b._c`` may be imported only by
  modules inside the package ``a.b`` (so the top-level helpers ``_validate``,
  ``_progress``, ``_parallel`` serve the whole package, while
  ``shape._kernels`` serves only ``shape/``);
- no function longer than 80 lines without a docstring.
"""

import ast
from pathlib import Path

import networkx as nx
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "sketchsoup_nb"
ROOT = PACKAGE.name

#: Private-looking attributes that are public API of the standard library.
STDLIB_PRIVATE_API = {"_replace", "_asdict", "_fields", "_make"}


def _modules():
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_package)
    return out


MODULES = _modules()


def _resolve(module, is_package, node):
    """Absolute name of the module an ``ImportFrom`` names (None if outside the package)."""
    if node.level == 0:
        base = node.module or ""
    else:
        parts = module.split(".")
        if not is_package:
            parts = parts[:-1]
        parts = parts[: len(parts) - (node.level - 1)]
        base = ".".join(parts + ([node.module] if node.module else []))
    return base if base.split(".")[0] == ROOT else None


def _imports(module):
    """(imported module, names, line) for every import of ``module`` into the package."""
    path, is_package = MODULES[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == ROOT:
                    out.append((alias.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node)
            if base is None:
                continue
            names = [a.name for a in node.names]
            submodules = [f"{base}.{n}" for n in names if f"{base}.{n}" in MODULES]
            attributes = [n for n in names if f"{base}.{n}" not in MODULES]
            for sub in submodules:
                out.append((sub, [], node.lineno))
            if attributes:
                out.append((base, attributes, node.lineno))
    return out


def _is_private(name):
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_module_violation(importer, imported):
    """The private component of ``imported`` that ``importer`` may not reach, if any."""
    parts = imported.split(".")
    for depth in range(1, len(parts)):
        if _is_private(parts[depth]):
            owner = ".".join(parts[:depth])
            if not (importer == owner or importer.startswith(owner + ".")):
                return imported
    return None


def test_the_walker_sees_the_package():
    assert f"{ROOT}.shape" in MODULES and f"{ROOT}.collection._paths" in MODULES
    edges = {m for imported, _, _ in _imports(f"{ROOT}.collection._paths") for m in [imported]}
    assert f"{ROOT}.errors" in edges


def test_no_import_cycle():
    graph = nx.DiGraph()
    for module in MODULES:
        graph.add_node(module)
        for imported, _, _ in _imports(module):
            target = imported if imported in MODULES else imported.rsplit(".", 1)[0]
            # Importing a submodule first imports its ancestors, which are
            # already being imported when the submodule runs: not an edge.
            if target != module and not module.startswith(target + "."):
                graph.add_edge(module, target)
    cycles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    assert not cycles, f"import cycles: {cycles}"


def test_no_private_name_crosses_a_module():
    bad = []
    for module in MODULES:
        for imported, names, line in _imports(module):
            where = f"{MODULES[module][0].relative_to(PACKAGE.parent)}:{line}"
            if _private_module_violation(module, imported):
                bad.append(f"{where} imports the private module {imported}")
            bad += [f"{where} imports {imported}.{n}" for n in names if _is_private(n)]
    assert not bad, "\n".join(bad)


def test_no_private_attribute_of_another_object():
    bad = []
    for path, _ in MODULES.values():
        tree = ast.parse(path.read_text(), filename=str(path))
        own = _defined_here(tree)
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and _is_private(node.attr)):
                continue
            if node.attr in STDLIB_PRIVATE_API:
                continue
            value = node.value
            if node.attr in own or isinstance(value, ast.Name) and value.id in {"self", "cls"}:
                continue
            if isinstance(value, ast.Call) and getattr(value.func, "id", None) == "super":
                continue
            bad.append(
                f"{path.relative_to(PACKAGE.parent)}:{node.lineno} reads {ast.unparse(node)}"
            )
    assert not bad, "\n".join(bad)


def _defined_here(tree):
    """Names a module defines itself: its classes, functions, methods and ``self.x`` attributes.

    A private name is private to the module that defines it, so reading
    ``other._x`` is fine where this module's own class gives objects ``_x``.
    """
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            names.add(node.name)
            if isinstance(node, ast.ClassDef):
                # Name mangling: ``__x`` inside class C is ``_C__x``.
                names |= {f"_{node.name}{n}" for n in list(names) if n.startswith("__")}
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
    return names


@pytest.mark.parametrize("module", sorted(MODULES))
def test_long_functions_have_docstrings(module):
    path, _ = MODULES[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    long_undocumented = [
        f"{node.name} (line {node.lineno}, {node.end_lineno - node.lineno + 1} lines)"
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > 80
        and ast.get_docstring(node) is None
    ]
    assert not long_undocumented, f"{module}: {long_undocumented}"
