"""The package's floors run one way: no import cycle among the modules of pi_robust, counting
the imports inside functions too, and docs/architecture.rst shows the floors the code has.

Four convenience methods reach upward, each allowed only as a one-line delegation to the module
that owns the work (the method's body: the import, then ``return`` of one call):
``IoLinearizingController.report`` (analysis), ``IoLinearizingController.export_c`` and
``.export_design`` (export_c) and ``ControlAffineSystem.compile`` (codegen).
"""

import ast
import re
from pathlib import Path

import pytest

import pi_robust

PACKAGE = Path(pi_robust.__file__).resolve().parent
DOC = Path(__file__).resolve().parents[1] / "docs" / "architecture.rst"

#: (importer, imported) -> the methods that may hold that import, each as a one-line delegation.
DELEGATIONS = {("controller", "analysis"): {"IoLinearizingController.report"},
               ("controller", "export_c"): {"IoLinearizingController.export_c", "IoLinearizingController.export_design"},
               ("symbolic", "codegen"): {"ControlAffineSystem.compile"}}


def _modules():
    """Each module's syntax tree; a compiled extension (``_core``) as an empty one."""
    trees = {p.stem: ast.parse(p.read_text(encoding="utf-8")) for p in sorted(PACKAGE.glob("*.py"))}
    for p in PACKAGE.glob("*"):
        if p.suffix in (".so", ".pyd"):
            trees.setdefault(p.name.split(".")[0], ast.Module(body=[], type_ignores=[]))
    return trees


def _imports(tree, modules):
    """(imported module, the enclosing 'Class.function' or '' at module level) of every relative
    import; ``from . import name`` of a name that is no module is an import of the package."""
    found = []

    def visit(node, where):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, child.name)
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, f"{where}.{child.name}" if where else child.name)
            else:
                if isinstance(child, ast.ImportFrom) and child.level == 1:
                    if child.module:
                        found.append((child.module.split(".")[0], where))
                    else:
                        found.extend((a.name if a.name in modules else "__init__", where) for a in child.names)
                visit(child, where)

    visit(tree, "")
    return found


def _graph(trees):
    """The import graph without the allowed delegations, and the delegations found."""
    edges, delegations = {}, {}
    for name, tree in trees.items():
        edges[name] = set()
        for target, where in _imports(tree, trees):
            if target == name:
                continue
            if (name, target) in DELEGATIONS:
                delegations.setdefault((name, target), set()).add(where)
            else:
                edges[name].add(target)
    return edges, delegations


def _floors(edges):
    """Floor of each module: 0 for one that imports none of the package, else one above the
    highest module it imports. Raises AssertionError naming a cycle."""
    floors = {}

    def floor(m, path):
        if m in path:
            cycle = path[path.index(m):] + [m]
            raise AssertionError("import cycle: " + " -> ".join(cycle))
        if m not in floors:
            floors[m] = 1 + max((floor(d, path + [m]) for d in sorted(edges.get(m, ()))), default=-1)
        return floors[m]

    for m in sorted(edges):
        floor(m, [])
    return floors


def _function(tree, qualname):
    node = tree
    for part in qualname.split("."):
        node = next(n for n in node.body if isinstance(n, (ast.ClassDef, ast.FunctionDef)) and n.name == part)
    return node


def test_no_import_cycle():
    _floors(_graph(_modules())[0])


def test_upward_imports_are_one_line_delegations():
    trees = _modules()
    _, delegations = _graph(trees)
    assert set(delegations) == set(DELEGATIONS), f"the delegations are {sorted(delegations)}"
    for (importer, target), where in delegations.items():
        allowed = DELEGATIONS[(importer, target)]
        assert where == allowed, f"{importer} imports {target} in {sorted(where)}; {sorted(allowed)} do, and only they"
        for method in sorted(where):
            body = _function(trees[importer], method).body
            if isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                body = body[1:]  # the docstring
            assert len(body) == 2 and isinstance(body[0], ast.ImportFrom) and isinstance(body[1], ast.Return) \
                and isinstance(body[1].value, ast.Call), f"{method} must only import {target} and return one call"


def test_the_detector_checks_catch_a_cycle():
    """The cycle check itself can fail: a back arrow added to the real graph is reported."""
    edges, _ = _graph(_modules())
    edges["signals"].add("simulate")  # simulate -> signals exists
    with pytest.raises(AssertionError, match="import cycle: .*signals.*simulate"):
        _floors(edges)


def _documented_floors():
    """docs/architecture.rst's floor table: rows ``<floor> | module, module, ...``."""
    rows = re.findall(r"^\s*(\d+)\s+\|\s+(.+?)\s*$", DOC.read_text(encoding="utf-8"), flags=re.M)
    assert rows, f"{DOC} has no floor table"
    return {m.strip().strip("`"): int(f) for f, mods in rows for m in mods.split(",")}


def test_docs_show_the_floors_the_code_has():
    floors = _floors(_graph(_modules())[0])
    documented = _documented_floors()
    assert documented == floors, (
        "docs/architecture.rst's floor table differs from the code's imports: "
        + ", ".join(f"{m}: documented {documented.get(m)}, code {floors.get(m)}"
                    for m in sorted(set(documented) | set(floors)) if documented.get(m) != floors.get(m)))


def test_importing_the_package_leaves_sympy_and_the_model_build_unloaded():
    """`import pi_robust` (about 0.4 s here) does not import sympy and codegen (0.5 s more):
    they load with the first symbolic model or the first batch of the built-in model."""
    import subprocess
    import sys

    code = ("import sys, pi_robust; "
            "print(sorted(m for m in ('sympy', 'pi_robust.codegen', 'pi_robust.symbolic') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
