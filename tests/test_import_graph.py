"""The graph of intra-project imports: no circles, and the layer rules of DESIGN.md.

Every module of ``tabular_mdps``, ``upg_theory``, ``proofs_check`` and ``figures`` is parsed with
:mod:`ast` (nothing is imported).  An edge ``a -> b`` is an ``import``/``from ... import`` in ``a``
that names project module ``b`` (``from pkg import name`` is an edge to ``pkg.name`` when that is a
module, else to ``pkg``), or an ``importlib.import_module`` call with a constant name.  Imports
inside a function body are *function-level* and kept apart from module-level ones (executed on
import, including class bodies and ``if``/``try`` blocks).

Claims checked:

(a) no circle among module-level imports in any package;
(b) no circle at all (module- or function-level) among the modules of ``proofs_check``;
(c) DESIGN.md's direction of imports: ``tabular_mdps`` imports nothing from ``upg_theory``,
    ``figures`` or ``proofs_check``; the library part of ``upg_theory`` never imports the
    application modules (``upg_theory.cli``, ``.verify``, ``.experiments``, ``.check``);
    ``proofs_check`` imports from ``upg_theory`` only ``upg_theory.bounds`` and what that module
    itself imports.

Violations that existed when this test was written are named in the allow-lists below, each with
its reason; any new one fails.  An allow-listed entry that disappears also fails, so the list
shrinks as the code is fixed.
"""

from __future__ import annotations

import ast
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tabular_mdps", "upg_theory", "proofs_check", "figures")
APPLICATION = ("upg_theory.cli", "upg_theory.verify", "upg_theory.experiments", "upg_theory.check")

#: Module-level circles that existed before this test, as the sorted tuple of their modules.
ALLOWED_MODULE_CYCLES: frozenset = frozenset()
#: Layer-rule violations that existed before this test: (importer, imported) -> reason.
ALLOWED_LAYER_VIOLATIONS = {
    ("proofs_check.verdicts", "upg_theory.verdicts"):
        "the verdict vocabulary is defined once, in upg_theory.verdicts (pure Python, no numpy), and "
        "re-exported by proofs_check.verdicts",
}


# --------------------------------------------------------------------------- parsing


def module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted module name of ``path`` (a ``.py`` file under ``root``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules(root: Path = ROOT, packages=PACKAGES) -> dict:
    """``{module name: path}`` of every ``.py`` file of ``packages`` under ``root``."""
    found = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            if "__pycache__" not in path.parts:
                found[module_name(path, root)] = path
    return found


def _resolve_base(node: ast.ImportFrom, current: str, is_package: bool) -> str:
    """The absolute module named by ``from <base> import ...`` in module ``current``."""
    if node.level == 0:
        return node.module or ""
    parts = current.split(".") if is_package else current.split(".")[:-1]
    parts = parts[: len(parts) - (node.level - 1)]
    return ".".join(parts + ([node.module] if node.module else []))


def _owner(name: str, modules) -> str | None:
    """The longest project module that is ``name`` or a package containing it."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _targets(node, current: str, is_package: bool, modules) -> list:
    """Project modules named by one import statement or ``importlib.import_module`` call."""
    names = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        base = _resolve_base(node, current, is_package)
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
    elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "import_module"
          and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
        names = [node.args[0].value]
    return [t for t in (_owner(n, modules) for n in names) if t and t != current]


def imports_of(source: str, current: str, is_package: bool, modules) -> tuple[set, set]:
    """``(module_level, function_level)`` project imports of one module's source."""
    top, inner = set(), set()

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            (inner if nested else top).update(_targets(child, current, is_package, modules))
            visit(child, nested)

    with warnings.catch_warnings():  # invalid escapes in a parsed module are not this test's business
        warnings.simplefilter("ignore")
        tree = ast.parse(source)
    visit(tree, False)
    return top, inner - top


def import_graph(root: Path = ROOT, packages=PACKAGES) -> tuple[dict, dict]:
    """``(module_level, function_level)``: each ``{module: set of imported project modules}``."""
    modules = project_modules(root, packages)
    top, inner = {}, {}
    for name, path in modules.items():
        top[name], inner[name] = imports_of(path.read_text(encoding="utf-8"), name, path.name == "__init__.py",
                                            modules)
    return top, inner


# --------------------------------------------------------------------------- graph algorithms


def cycles(graph: dict) -> set:
    """Every strongly connected component with a circle, as a sorted tuple of its modules.

    Tarjan's algorithm (iterative); a single module is a circle only if it imports itself.
    """
    index, low, on_stack, stack, out, counter = {}, {}, set(), [], set(), [0]
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter[0]; counter[0] += 1
        stack.append(start); on_stack.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        u = stack.pop(); on_stack.discard(u); comp.append(u)
                        if u == v:
                            break
                    if len(comp) > 1 or v in graph.get(v, ()):
                        out.add(tuple(sorted(comp)))
            elif w not in index:
                index[w] = low[w] = counter[0]; counter[0] += 1
                stack.append(w); on_stack.add(w)
                work.append((w, iter(sorted(graph.get(w, ())))))
            elif w in on_stack:
                low[v] = min(low[v], index[w])
    return out


def restrict(graph: dict, prefix: str) -> dict:
    """The subgraph on the modules of package ``prefix``."""
    inside = lambda m: m == prefix or m.startswith(prefix + ".")  # noqa: E731
    return {m: {t for t in ts if inside(t)} for m, ts in graph.items() if inside(m)}


def merged(*graphs) -> dict:
    """The union of several graphs on the same modules."""
    out = {}
    for gr in graphs:
        for m, ts in gr.items():
            out.setdefault(m, set()).update(ts)
    return out


def reachable(graph: dict, start: str) -> set:
    """Modules reachable from ``start`` (``start`` included)."""
    seen, todo = {start}, [start]
    while todo:
        for t in graph.get(todo.pop(), ()):
            if t not in seen:
                seen.add(t); todo.append(t)
    return seen


def _in(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def layer_violations(top: dict, inner: dict) -> set:
    """``(importer, imported)`` pairs breaking claim (c), at module or function level."""
    edges = merged(top, inner)
    bounds_needs = reachable(edges, "upg_theory.bounds") | {"upg_theory"}
    bad = set()
    for m, ts in edges.items():
        for t in ts:
            if _in(m, ("tabular_mdps",)) and _in(t, ("upg_theory", "figures", "proofs_check")):
                bad.add((m, t))
            elif _in(m, ("upg_theory",)) and not _in(m, APPLICATION) and _in(t, APPLICATION):
                bad.add((m, t))
            elif _in(m, ("proofs_check",)) and _in(t, ("upg_theory",)) and t not in bounds_needs:
                bad.add((m, t))
    return bad


# --------------------------------------------------------------------------- the claims


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_every_package_is_parsed_and_dynamic_imports_are_edges(graph):
    top, inner = graph
    for pkg in PACKAGES:
        assert pkg in top and any(m.startswith(pkg + ".") for m in top), pkg
    # proofs_check.bounds_agreement reaches upg_theory.bounds only through importlib.import_module
    assert "upg_theory.bounds" in inner["proofs_check.bounds_agreement"]


def test_no_module_level_import_circle_in_any_package(graph):
    top, _ = graph
    found = cycles(top)
    assert found - ALLOWED_MODULE_CYCLES == set(), f"new module-level import circles: {found - ALLOWED_MODULE_CYCLES}"
    assert ALLOWED_MODULE_CYCLES - found == set(), "allow-listed circles are gone; remove them from the list"


def test_proofs_check_has_no_import_circle_even_through_function_level_imports(graph):
    found = cycles(restrict(merged(*graph), "proofs_check"))
    assert found == set(), f"import circles in proofs_check: {found}"


def test_imports_follow_the_layers_of_design_md(graph):
    found = layer_violations(*graph)
    allowed = set(ALLOWED_LAYER_VIOLATIONS)
    assert found - allowed == set(), f"imports against DESIGN.md's layers: {sorted(found - allowed)}"
    assert allowed - found == set(), f"allow-listed violations are gone; remove them: {sorted(allowed - found)}"


# --------------------------------------------------------------------------- power of the checks


def _write(root: Path, files: dict):
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")


def test_a_circle_added_on_purpose_is_found(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "from .b import x\n", "pkg/b.py": "from . import c\n",
                      "pkg/c.py": "import pkg.a\n", "pkg/d.py": "from pkg.a import y\n"})
    top, inner = import_graph(tmp_path, ("pkg",))
    assert cycles(top) == {("pkg.a", "pkg.b", "pkg.c")}


def test_a_circle_closed_by_a_function_level_import_is_found_only_in_the_merged_graph(tmp_path):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/a.py": "from .b import x\n",
                      "pkg/b.py": "def f():\n    from .a import y\n    return y\n",
                      "pkg/c.py": "import importlib\n\ndef g():\n    return importlib.import_module('pkg.a')\n"})
    top, inner = import_graph(tmp_path, ("pkg",))
    assert cycles(top) == set()
    assert inner["pkg.b"] == {"pkg.a"} and inner["pkg.c"] == {"pkg.a"}
    assert cycles(merged(top, inner)) == {("pkg.a", "pkg.b")}


def test_a_layer_violation_added_on_purpose_is_found():
    top = {"tabular_mdps.model": {"upg_theory.bounds"}, "upg_theory.bounds": set(),
           "upg_theory.estimators": {"upg_theory.verify.report"}, "upg_theory.verify.report": set(),
           "proofs_check.x": {"upg_theory.bounds", "upg_theory.estimators"}}
    assert layer_violations(top, {}) == {("tabular_mdps.model", "upg_theory.bounds"),
                                         ("upg_theory.estimators", "upg_theory.verify.report"),
                                         ("proofs_check.x", "upg_theory.estimators")}
