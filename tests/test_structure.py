"""The repository's structural rules, checked on the sources (by ``ast``, nothing imported).

- no module of the project over 600 lines;
- no import cycle between the project's modules (function-level imports included: a
  cycle hidden inside a function is still a cycle);
- no ``sys.path`` edits inside the packages (``orchestrator``, the FMU sources' support
  packages, ``benchmarks``): a package finds its modules by being installed (or, for
  ``benchmarks``, by being run as ``python3 -m benchmarks.run`` from the checkout root), not
  by patching the path (``sys.path.remove`` is allowed: it adds no way to find a module, and
  the slave layer uses it to take pythonfmu's ``resources/`` entries off again);
- no private name imported across modules (``from .x import _y``);
- the orchestrator's packages in layers (``LAYERS``): a module imports only modules of its own
  package and of the layers below it, never one above (``fmubuild`` sits beside them, on
  ``core`` alone); every package of ``orchestrator/`` is placed in a layer;
- statuses are enums, never string literals: no ``x.state = "..."``, no ``status="..."``, no
  ``{"status": "..."}``, no comparison of a ``status`` or ``state`` with a string literal
  (``RunStatus``, ``PointStatus``, ``SlaveState`` name them).

Each rule reports every offender at once, with file and line.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 600
# The project's Python code: the packages, the FMU sources, the entry points and the scripts.
CODE_FOLDERS = ("orchestrator", "fmus", "benchmarks", "tools")
TOP_LEVEL_SCRIPTS = ("build_fmus.py",)
# Packages: importable code that must not edit sys.path. tools/ is a folder of scripts (no
# __init__.py), not a package, so it is not listed.
PACKAGES = ("orchestrator", "fmus/quadmodel", "benchmarks")
# The orchestrator's layers, lowest first (docs/architecture.md): a module of a layer imports
# modules of its own layer and of the layers below only. Annotation-only imports (under
# ``if TYPE_CHECKING:``) are not run and do not count. The package ``orchestrator`` itself (the
# lazy public API) and ``orchestrator.__main__`` sit on top of everything.
LAYERS = (("core",), ("fmi",), ("system", "ssp"), ("results",), ("master",), ("analysis",), ("views",),
          ("studies",), ("cli",))
# Packages outside the layers, with the layers they may import: the FMU builder needs only core.
# BESIDE_USERS: who may import them: the command line builds missing FMUs with it, the master's
# compiled stepping kernel (master/kernel) is built with its compiler and build folders.
BESIDE = {"fmubuild": ("core",)}
BESIDE_USERS = {"fmubuild": ("cli", "master")}


def _python_files(folders=CODE_FOLDERS, scripts=TOP_LEVEL_SCRIPTS) -> list[Path]:
    files = [ROOT / s for s in scripts if (ROOT / s).is_file()]
    for folder in folders:
        files += sorted(p for p in (ROOT / folder).rglob("*.py")
                        if "build" not in p.relative_to(ROOT).parts[:1] and "__pycache__" not in p.parts)
    return files


def _module_name(path: Path, root: Path = ROOT) -> str:
    """Dotted name of a module file (``orchestrator/system/__init__.py`` -> ``orchestrator.system``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _package_modules(root: Path = ROOT) -> dict[str, Path]:
    return {_module_name(p, root): p for p in (root / "orchestrator").rglob("*.py") if "__pycache__" not in p.parts}


def _type_checking_lines(tree: ast.AST) -> set[int]:
    """The lines inside ``if TYPE_CHECKING:`` blocks (imports for annotations only)."""
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING"):
            for child in node.body:
                lines |= set(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def _imports(path: Path, modules: dict[str, Path], root: Path = ROOT,
             run_time_only: bool = False) -> list[tuple[str, int]]:
    """(imported project module, line) of every import in ``path``, at any depth (without those
    under ``if TYPE_CHECKING:`` when ``run_time_only``)."""
    name = _module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    tree = ast.parse(path.read_text(), str(path))
    skipped = _type_checking_lines(tree) if run_time_only else set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skipped:
            continue
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            for alias in node.names:       # "from . import x": the submodule x, when it is one
                sub = f"{base}.{alias.name}"
                found.append((sub if sub in modules else base, node.lineno))
    return [(m, line) for m, line in found if m in modules and m != name]


def _layer_of(module: str) -> str | None:
    """The package of ``orchestrator.<package>...`` (None for the top: the package itself, __main__)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] != "__main__") else None


def _layer_violations(modules: dict[str, Path], root: Path = ROOT) -> list[str]:
    """Every run-time import from a layer into a layer above it (or beside: fmubuild), with file and line."""
    rank = {package: level for level, row in enumerate(LAYERS) for package in row}
    wrong: list[str] = []
    for name, path in sorted(modules.items()):
        home = _layer_of(name)
        if home is None:
            continue
        for target, line in _imports(path, modules, root, run_time_only=True):
            there = _layer_of(target)
            if there is None or there == home:
                continue
            if home in BESIDE:
                allowed = there in BESIDE[home]
            elif there in BESIDE:
                allowed = home in BESIDE_USERS.get(there, ())
            else:
                allowed = there in rank and home in rank and rank[there] <= rank[home]
            found = f"{path.relative_to(root)}:{line}: {name} ({home}) imports {target} ({there})"
            if not allowed and found not in wrong:
                wrong.append(found)
    return wrong


def _cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan), i.e. the import cycles."""
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in list(graph):
        if v not in index:
            visit(v)
    return cycles


def _sys_path_edits(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every ``sys.path.<method>(...)`` call and ``sys.path = ...`` assignment."""
    edits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            owner = node.func.value
            if (isinstance(owner, ast.Attribute) and owner.attr == "path" and isinstance(owner.value, ast.Name)
                    and owner.value.id == "sys" and node.func.attr not in ("index", "count", "copy", "remove")):
                # remove: taking an entry off finds no module; the slave layer undoes pythonfmu's additions
                edits.append((node.lineno, f"sys.path.{node.func.attr}(...)"))
        if isinstance(node, (ast.Assign, ast.AugAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:
                if t.__class__ is ast.Subscript:
                    t = t.value
                if (isinstance(t, ast.Attribute) and t.attr == "path" and isinstance(t.value, ast.Name)
                        and t.value.id == "sys"):
                    edits.append((node.lineno, "sys.path assigned"))
    return edits


def test_no_module_is_over_600_lines():
    too_long = [f"{p.relative_to(ROOT)}: {n} lines" for p in _python_files()
                if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not too_long, f"modules over {MAX_LINES} lines:\n" + "\n".join(too_long)


def test_no_import_cycle_between_project_modules():
    modules = _package_modules()
    graph = {name: sorted({m for m, _ in _imports(path, modules)}) for name, path in modules.items()}
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_check_finds_a_cycle_hidden_in_a_function(tmp_path):
    """The checker itself: two modules importing each other, one of them inside a function."""
    package = tmp_path / "orchestrator"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from . import b\n")
    (package / "b.py").write_text("def f():\n    from .sub.c import g\n")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "c.py").write_text("import orchestrator.a\n")
    (package / "d.py").write_text("from .a import x\n")          # imports, but no cycle
    modules = _package_modules(tmp_path)
    graph = {n: sorted({m for m, _ in _imports(p, modules, tmp_path)}) for n, p in modules.items()}
    assert _cycles(graph) == [["orchestrator.a", "orchestrator.b", "orchestrator.sub.c"]]


def test_no_sys_path_edits_in_the_packages():
    # build_fmus.py too: it is installed as a module (pyproject's py-modules), not run from the checkout only
    paths = [path for folder in PACKAGES for path in sorted((ROOT / folder).rglob("*.py"))]
    paths += [ROOT / script for script in TOP_LEVEL_SCRIPTS]
    edits = [f"{path.relative_to(ROOT)}:{line}: {what}"
             for path in paths for line, what in _sys_path_edits(ast.parse(path.read_text(), str(path)))]
    assert not edits, "sys.path edits inside packages:\n" + "\n".join(edits)


def test_every_code_folder_that_is_a_package_is_checked_for_sys_path_edits():
    """A folder of CODE_FOLDERS with an ``__init__.py`` (benchmarks; tools/ once it gets one)
    is a package, so it must be in PACKAGES."""
    packages = [folder for folder in CODE_FOLDERS if (ROOT / folder / "__init__.py").is_file()]
    assert "benchmarks" in packages
    assert not set(packages) - set(PACKAGES), f"packages not in PACKAGES: {sorted(set(packages) - set(PACKAGES))}"


@pytest.mark.parametrize("snippet, expected", [
    ("import sys\nsys.path.insert(0, 'x')\n", 1),
    ("import sys\nsys.path.append('x')\n", 1),
    ("import sys\nsys.path = ['x']\n", 1),
    ("import sys\nsys.path[:0] = ['x']\n", 1),
    ("import sys\nprint(sys.path, sys.path.index('x'))\n", 0),
])
def test_the_sys_path_check_sees_edits(snippet, expected):
    """The checker itself: the ways of editing sys.path are found, reading it is not."""
    assert len(_sys_path_edits(ast.parse(snippet))) == expected


def test_no_private_name_is_imported_across_modules():
    private = []
    for path in _python_files(folders=("orchestrator",), scripts=()):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("orchestrator")):
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        private.append(f"{path.relative_to(ROOT)}:{node.lineno}: "
                                       f"from {'.' * node.level}{node.module or ''} import {alias.name}")
    assert not private, "private names imported across modules:\n" + "\n".join(private)


def test_every_package_of_the_orchestrator_is_in_a_layer():
    placed = {package for row in LAYERS for package in row} | set(BESIDE)
    packages = {p.parent.name for p in (ROOT / "orchestrator").glob("*/__init__.py")}
    assert packages - placed == set(), f"packages in no layer of LAYERS/BESIDE: {sorted(packages - placed)}"
    assert placed - packages == set(), f"layers naming no package: {sorted(placed - packages)}"
    loose = sorted(p.name for p in (ROOT / "orchestrator").glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert not loose, f"modules outside the packages (put each in the package of its role): {loose}"


def test_the_layers_import_downwards_only():
    wrong = _layer_violations(_package_modules())
    assert not wrong, "imports into a higher layer:\n" + "\n".join(wrong)


def test_the_layer_check_finds_an_upward_import(tmp_path):
    """The checker itself: core importing master is found, in a function too; master importing core
    is fine; an annotation-only import is not counted; fmubuild may import core only."""
    package = tmp_path / "orchestrator"
    for sub in ("core", "master", "fmubuild", "results"):
        (package / sub).mkdir(parents=True)
        (package / sub / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "core" / "a.py").write_text("def f():\n    from ..master import b\n")
    (package / "core" / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                           "    from ..results import r\n")
    (package / "results" / "r.py").write_text("from ..core import c\n")
    (package / "master" / "b.py").write_text("from ..core import a\nfrom ..results import r\n")
    (package / "fmubuild" / "x.py").write_text("from ..core import a\nfrom ..results.r import y\n")
    (package / "results" / "z.py").write_text("from ..fmubuild import x\n")
    wrong = _layer_violations(_package_modules(tmp_path), tmp_path)
    assert [w.split(": ", 1)[1] for w in wrong] == [
        "orchestrator.core.a (core) imports orchestrator.master.b (master)",
        "orchestrator.fmubuild.x (fmubuild) imports orchestrator.results.r (results)",
        "orchestrator.results.z (results) imports orchestrator.fmubuild.x (fmubuild)"]


def _status_literals(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, what) of every status or state written as a string literal (see the module docstring)."""
    def is_str(node) -> bool:
        return isinstance(node, ast.Constant) and isinstance(node.value, str)

    def is_word(node) -> bool:     # a status-like literal: "error", "not run" (not a sentence of text)
        return is_str(node) and re.fullmatch(r"[a-z_]+( [a-z_]+)?", node.value) is not None

    def names_status(node) -> bool:
        if isinstance(node, ast.Attribute):
            return node.attr in ("state", "status")
        if isinstance(node, ast.Name):
            return node.id in ("state", "status")
        if isinstance(node, ast.Subscript):
            return is_str(node.slice) and node.slice.value == "status"
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get":
            return bool(node.args) and is_str(node.args[0]) and node.args[0].value == "status"
        return False

    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and is_word(node.value):
            found += [(node.lineno, f"{ast.unparse(t)} = {node.value.value!r}") for t in node.targets
                      if isinstance(t, ast.Attribute) and t.attr == "state"]
        elif isinstance(node, ast.Call):
            found += [(node.lineno, f"status={k.value.value!r}") for k in node.keywords
                      if k.arg == "status" and is_word(k.value)]
        elif isinstance(node, ast.Dict):
            found += [(node.lineno, f"{{'status': {v.value!r}}}") for k, v in zip(node.keys, node.values)
                      if k is not None and is_str(k) and k.value == "status" and is_word(v)]
        elif isinstance(node, ast.Compare) and names_status(node.left):
            for comparator in node.comparators:
                options = comparator.elts if isinstance(comparator, (ast.Tuple, ast.List, ast.Set)) else [comparator]
                found += [(node.lineno, f"{ast.unparse(node.left)} compared with {o.value!r}")
                          for o in options if is_word(o)]
    return found


def test_statuses_are_enums_not_string_literals():
    found = [f"{path.relative_to(ROOT)}:{line}: {what}"
             for path in _python_files(folders=("orchestrator",), scripts=())
             for line, what in _status_literals(ast.parse(path.read_text(), str(path)))]
    assert not found, "statuses written as string literals (use RunStatus, PointStatus, SlaveState):\n" + \
        "\n".join(found)


@pytest.mark.parametrize("snippet, expected", [
    ("slave.state = 'fatal'\n", 1),
    ("row.update(status='error', error=None)\n", 1),
    ("row = {'status': 'not run'}\n", 1),
    ("printed = {'status': 'bounded (Figs. 9-11)'}\n", 0),
    ("ok = row['status'] in ('crashed', RunStatus.FAILED)\n", 1),
    ("ok = metrics.get('status') == 'completed'\n", 1),
    ("slave.state = SlaveState.FATAL\nrow = {'status': PointStatus.ERROR}\nok = row['status'] == RunStatus.FAILED\n", 0),
])
def test_the_status_check_sees_literals(snippet, expected):
    """The checker itself: each way of writing a status as a literal is found, enum members are not."""
    assert len(_status_literals(ast.parse(snippet))) == expected
