"""Every public function, class and method documents its parameters, numpydoc style.

"Public" = a name without a leading underscore, in a module whose path has no part with a
leading underscore (``__init__.py`` counts as public). The modules are read with ``ast``, not
imported, so the check is fast and runs no FMU code. For each public function, public method
(``__init__`` included, other dunder methods excluded) and public class, the docstring must
exist and its numpydoc ``Parameters`` (or ``Other Parameters``) section must name every
parameter of the signature (``self``/``cls`` excluded; ``*args``/``**kwargs`` may be written
with or without their stars), and nothing that is not one. A class documents the parameters of
its ``__init__`` in the class docstring; a dataclass's init fields count as its parameters and
may be listed under ``Parameters`` or ``Attributes``. Every docstring of the scanned modules,
private ones included, must also be numpydoc rather than Google (``Args:``) or Sphinx
(``:param x:``) style.

All violations are reported at once, as ``path:line: message``, with a count per module.
"""
from __future__ import annotations

import ast
import re
import textwrap
import warnings
from collections import Counter
from pathlib import Path

import pytest

docscrape = pytest.importorskip("numpydoc.docscrape")

ROOT = Path(__file__).resolve().parent.parent

# the project's code: the orchestrator, the FMU sources, the builder, the benchmarks, the tools;
# any other top-level package (the builder package) is picked up by _top_level_packages()
SCANNED = ["orchestrator", "fmus", "benchmarks", "tools", "build_fmus.py"]
NOT_SCANNED = {"tests", "docs", ".venv", "build", "dist"}

_GOOGLE_SECTION = re.compile(
    r"^\s*(Args|Arguments|Kwargs|Keyword Args|Keyword Arguments|Parameters|Params|Returns?|"
    r"Yields?|Raises|Attributes|Examples?|Notes?|Todo|Warnings?|See Also|References)\s*:\s*$",
    re.MULTILINE)
_SPHINX_FIELD = re.compile(r"^\s*:(param|parameter|arg|argument|key|keyword|type|returns?|rtype|"
                           r"raises?|except|exception|ivar|cvar|var|vartype)\b[^:\n]*:",
                           re.MULTILINE)
_DATACLASS_NAMES = {"dataclass", "dataclasses.dataclass"}


def _top_level_packages() -> list[str]:
    return sorted(p.name for p in ROOT.iterdir()
                  if p.is_dir() and (p / "__init__.py").is_file()
                  and p.name not in NOT_SCANNED and not p.name.startswith("."))


def project_modules() -> list[Path]:
    """The public Python modules of the project, sorted."""
    files: set[Path] = set()
    for name in set(SCANNED) | set(_top_level_packages()):
        path = ROOT / name
        if path.is_file():
            files.add(path)
        elif path.is_dir():
            files.update(path.rglob("*.py"))
    return sorted(f for f in files if _is_public_path(f.relative_to(ROOT)))


def _is_public_path(rel: Path) -> bool:
    parts = list(rel.parts[:-1]) + [rel.stem]
    return all(part == "__init__" or not part.startswith("_") for part in parts)


def _is_public(name: str) -> bool:
    return not name.startswith("_")


def _dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return ""


def _decorators(node) -> set[str]:
    return {_dotted(d) for d in node.decorator_list}


def _signature_names(func, *, is_method: bool) -> list[str]:
    args = func.args
    positional = [a.arg for a in args.posonlyargs + args.args]
    decorators = _decorators(func)
    if is_method and "staticmethod" not in decorators and positional:
        positional = positional[1:]          # self / cls
    names = positional
    if args.vararg:
        names.append("*" + args.vararg.arg)
    names += [a.arg for a in args.kwonlyargs]
    if args.kwarg:
        names.append("**" + args.kwarg.arg)
    return names


def _dataclass_fields(cls: ast.ClassDef) -> list[str]:
    fields = []
    for stmt in cls.body:
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        annotation = ast.unparse(stmt.annotation)
        if "ClassVar" in annotation or annotation.split(".")[-1] == "KW_ONLY":
            continue
        value = stmt.value
        if (isinstance(value, ast.Call) and _dotted(value).endswith("field")
                and any(k.arg == "init" and isinstance(k.value, ast.Constant) and k.value.value is False
                        for k in value.keywords)):
            continue
        fields.append(stmt.target.id)
    return fields


def _is_dataclass(cls: ast.ClassDef) -> bool:
    return bool(_decorators(cls) & _DATACLASS_NAMES)


def _is_namedtuple(cls: ast.ClassDef) -> bool:
    return any(_dotted(b).split(".")[-1] == "NamedTuple" for b in cls.bases)


def _parse(doc: str):
    """The numpydoc sections of a docstring, and the problems numpydoc found parsing it."""
    problems = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            parsed = docscrape.NumpyDocString(textwrap.dedent(doc))
        except Exception as exc:  # numpydoc raises ValueError (and others) on malformed sections
            return None, [f"numpydoc cannot parse the docstring: {exc}"]
    problems += [f"numpydoc: {w.message}" for w in caught]
    return parsed, problems


def _documented(parsed, sections=("Parameters", "Other Parameters")) -> list[str]:
    names = []
    for section in sections:
        for param in parsed[section]:
            names += [n.strip() for n in param.name.split(",") if n.strip()]
    return names


def _normalise(name: str) -> str:
    return name.lstrip("*")


def _compare(where: str, expected: list[str], documented: list[str], section: str,
             claimed: list[str] | None = None) -> list[str]:
    """Problems: expected names not documented, and ``claimed`` names (default: the documented
    ones) that are not expected."""
    problems = []
    claimed = documented if claimed is None else claimed
    missing = [n for n in expected if _normalise(n) not in {_normalise(d) for d in documented}]
    extra = [d for d in claimed if _normalise(d) not in {_normalise(n) for n in expected}]
    if missing:
        problems.append(f"{where}: {section} does not document {', '.join(missing)}")
    if extra:
        problems.append(f"{where}: {section} documents {', '.join(extra)}, not in the signature")
    return problems


def _style_problems(doc: str) -> list[str]:
    problems = []
    for match in _GOOGLE_SECTION.finditer(doc):
        problems.append(f"Google-style section {match.group(0).strip()!r} (use a numpydoc "
                        f"heading underlined with dashes)")
    for match in _SPHINX_FIELD.finditer(doc):
        problems.append(f"Sphinx field {match.group(0).strip()!r} (use a numpydoc section)")
    return problems


def check_source(source: str, filename: str = "<source>") -> list[tuple[int, str]]:
    """The violations in one module's source, as (line, message) pairs."""
    tree = ast.parse(source, filename=filename)
    found: list[tuple[int, str]] = []

    # style: every docstring of the module, private ones included
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                found += [(node.body[0].lineno, p) for p in _style_problems(doc)]

    def check_function(func, qualname: str, *, is_method: bool) -> None:
        decorators = _decorators(func)
        if any(d.endswith((".setter", ".deleter")) for d in decorators) or "overload" in decorators \
                or "typing.overload" in decorators:
            return
        where = f"{qualname}()"
        doc = ast.get_docstring(func)
        expected = _signature_names(func, is_method=is_method)
        if not doc:
            found.append((func.lineno, f"{where}: no docstring"))
            return
        parsed, problems = _parse(doc)
        found.extend((func.lineno, f"{where}: {p}") for p in problems)
        if parsed is None:
            return
        found.extend((func.lineno, p) for p in _compare(where, expected, _documented(parsed),
                                                         "Parameters"))

    def check_class(cls: ast.ClassDef, qualname: str) -> None:
        doc = ast.get_docstring(cls)
        init = next((s for s in cls.body if isinstance(s, (ast.FunctionDef, ast.AsyncFunctionDef))
                     and s.name == "__init__"), None)
        if init is not None:
            expected, sections = _signature_names(init, is_method=True), ("Parameters", "Other Parameters")
        elif _is_dataclass(cls) or _is_namedtuple(cls):
            expected, sections = _dataclass_fields(cls), ("Parameters", "Other Parameters", "Attributes")
        else:
            expected, sections = [], ("Parameters",)
        if not doc:
            found.append((cls.lineno, f"class {qualname}: no docstring"))
        else:
            parsed, problems = _parse(doc)
            found.extend((cls.lineno, f"class {qualname}: {p}") for p in problems)
            if parsed is not None:
                documented = _documented(parsed, sections)
                claimed = _documented(parsed)          # Parameters / Other Parameters only
                label = " / ".join(s for s in sections if s != "Other Parameters")
                if init is None and not (_is_dataclass(cls) or _is_namedtuple(cls)):
                    expected = claimed                 # an inherited __init__: not checked
                found.extend((cls.lineno, p) for p in _compare(f"class {qualname}", expected,
                                                                documented, label, claimed))
        for stmt in cls.body:
            if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if stmt.name == "__init__":
                    continue          # documented in the class docstring, checked above
                if stmt.name.startswith("__") and stmt.name.endswith("__"):
                    continue
                if _is_public(stmt.name):
                    check_function(stmt, f"{qualname}.{stmt.name}", is_method=True)
            elif isinstance(stmt, ast.ClassDef) and _is_public(stmt.name):
                check_class(stmt, f"{qualname}.{stmt.name}")

    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef)) and _is_public(stmt.name):
            check_function(stmt, stmt.name, is_method=False)
        elif isinstance(stmt, ast.ClassDef) and _is_public(stmt.name):
            check_class(stmt, stmt.name)
    return sorted(set(found))


def test_every_public_parameter_is_documented_numpydoc_style():
    report, per_module = [], Counter()
    for path in project_modules():
        rel = path.relative_to(ROOT).as_posix()
        for line, message in check_source(path.read_text(encoding="utf-8"), rel):
            report.append(f"{rel}:{line}: {message}")
            per_module[rel] += 1
    counts = "\n".join(f"  {n:4d}  {m}" for m, n in sorted(per_module.items()))
    assert not report, (f"{len(report)} docstring problems in {len(per_module)} modules:\n{counts}\n\n"
                        + "\n".join(report))


# --- the checker itself: each rule must be able to fail ---------------------------------------

GOOD = '''
"""A module."""


def area(width, height=1.0, *args, scale, **kwargs):
    """The area.

    Parameters
    ----------
    width, height : float
        The sides [m].
    *args : float
        Ignored.
    scale : float
        A factor.
    **kwargs
        Ignored.

    Returns
    -------
    float
    """


class Box:
    """A box.

    Parameters
    ----------
    size : float
        The side [m].
    """

    def __init__(self, size):
        self.size = size

    def grow(self, by):
        """Grow.

        Parameters
        ----------
        by : float
            The increment.
        """

    @property
    def volume(self):
        """The volume."""

    @volume.setter
    def volume(self, value):
        pass

    def __repr__(self):
        return "Box"

    def _hidden(self, x):
        pass


def _private(x):
    pass


class _Private:
    def method(self, x):
        pass
'''


def _messages(source):
    return [m for _, m in check_source(textwrap.dedent(source))]


def test_checker_accepts_a_complete_numpydoc_module():
    assert _messages(GOOD) == []


def test_checker_names_a_missing_and_an_extra_parameter():
    source = GOOD.replace("    scale : float\n        A factor.\n", "    depth : float\n        No.\n")
    messages = _messages(source)
    assert sorted(messages) == ["area(): Parameters documents depth, not in the signature",
                                "area(): Parameters does not document scale"]


def test_checker_wants_init_parameters_in_the_class_docstring():
    source = GOOD.replace("    size : float\n        The side [m].\n", "    other : int\n        x\n")
    assert "class Box: Parameters does not document size" in _messages(source)


def test_checker_wants_method_and_function_docstrings():
    source = GOOD.replace('        """Grow.\n\n        Parameters\n        ----------\n'
                          '        by : float\n            The increment.\n        """\n', "        pass\n")
    assert _messages(source) == ["Box.grow(): no docstring"]


def test_checker_checks_dataclass_fields_and_skips_classvars():
    source = '''
from dataclasses import KW_ONLY, dataclass, field
from typing import ClassVar


@dataclass(frozen=True)
class Point:
    """A point.

    Attributes
    ----------
    x : float
        Abscissa.
    """
    x: float
    _: KW_ONLY
    y: float = 0.0
    kind: ClassVar[str] = "p"
    cache: dict = field(default_factory=dict, init=False)
'''
    assert _messages(source) == ["class Point: Parameters / Attributes does not document y"]


def test_checker_refuses_google_and_sphinx_styles():
    source = '''
def f(x):
    """Do it.

    Args:
        x: a value.
    """


def _g(y):
    """Do it.

    :param y: a value.
    """
'''
    messages = _messages(source)
    assert any("Google-style section 'Args:'" in m for m in messages), messages
    assert any("Sphinx field ':param y:'" in m for m in messages), messages
    assert "f(): Parameters does not document x" in messages


def test_checker_sees_private_paths_as_private():
    assert _is_public_path(Path("orchestrator/results/store.py"))
    assert _is_public_path(Path("orchestrator/__init__.py"))
    assert not _is_public_path(Path("orchestrator/__main__.py"))
    assert not _is_public_path(Path("orchestrator/_impl/x.py"))
    assert not _is_public_path(Path("orchestrator/_helpers.py"))
