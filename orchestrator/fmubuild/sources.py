"""The sources an FMU ships: collecting them, hashing them, and renaming their imports.

pythonfmu puts each FMU's ``resources/`` first on ``sys.path`` and imports by name, so in one
process the first loaded ``quadmodel`` would serve every FMU. So the script, its support
module, ``fmu_block.py`` and the ``quadmodel`` package are shipped as
``qfmi_<Name>_<hash8>_<module>``, where hash8 is :func:`sources_hash` of those sources, and
the ``quadmodel`` / ``fmu_support`` / ``fmu_block`` imports in the shipped files are
rewritten to match (:func:`rewrite_imports`).
"""
from __future__ import annotations

import ast
import hashlib
import re
from collections.abc import Sequence
from pathlib import Path

from ..core.errors import BuildError
from .locations import BLOCK_FILE, BLOCK_MODULE, show

__all__ = ["SHIPPED_MODULES", "collect_sources", "sources_hash", "rewrite_imports", "model_class_name"]

#: The module names the FMU scripts (quadmodel, fmu_support) and the support modules
#: (quadmodel, fmu_block) import by; shipped renamed.
SHIPPED_MODULES = ("quadmodel", "fmu_support", BLOCK_MODULE)


def collect_sources(script: Path, support: Path, quadmodel: Path | None,
                    support_module: str = "fmu_support") -> list[tuple[str, bytes]]:
    """The sources an FMU ships, before renaming.

    Parameters
    ----------
    script : pathlib.Path
        The block script.
    support : pathlib.Path
        The support module (``fmus/fmu_support.py`` or ``fmus/fmu_support3.py``).
    quadmodel : pathlib.Path or None
        The ``quadmodel`` package folder; None (or a missing folder) ships none.
    support_module : str, optional
        The module name the support module is shipped under (``fmu_support`` for FMI 2.0,
        ``fmu_support3`` for FMI 3.0).

    Returns
    -------
    list of (str, bytes)
        Sorted ``(name relative to resources/, content)`` pairs: the script, the support
        module, ``fmu_block.py`` and every file of ``quadmodel`` except caches.

    Raises
    ------
    OSError
        If a file cannot be read.
    """
    sources = [(script.name, script.read_bytes()), (support_module + ".py", support.read_bytes()),
               (BLOCK_MODULE + ".py", BLOCK_FILE.read_bytes())]
    if quadmodel is not None and quadmodel.is_dir():
        for path in sorted(quadmodel.rglob("*")):
            relative = path.relative_to(quadmodel)
            if path.is_file() and not _is_cache(relative):
                sources.append((f"quadmodel/{relative.as_posix()}", path.read_bytes()))
    return sorted(sources)


def _is_cache(relative: Path) -> bool:
    return (any(part == "__pycache__" or part.startswith(".") for part in relative.parts)
            or relative.suffix in (".pyc", ".pyo"))


def sources_hash(sources: Sequence[tuple[str, bytes]]) -> str:
    """The SHA-256 of named contents, independent of anything but names and bytes.

    Parameters
    ----------
    sources : sequence of (str, bytes)
        ``(name, content)`` pairs, in the order to hash them.

    Returns
    -------
    str
        The hex digest.
    """
    digest = hashlib.sha256()
    for name, data in sources:
        digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return digest.hexdigest()


def rewrite_imports(source: bytes, filename: str, prefix: str, renames: dict[str, str] | None = None) -> bytes:
    """Rewrite the ``quadmodel`` / ``fmu_support`` / ``fmu_block`` imports of one file.

    ``from quadmodel[.sub] import ...`` becomes ``from <prefix>quadmodel[.sub] import ...``;
    ``import quadmodel [as q]`` becomes ``import <prefix>quadmodel as quadmodel|q``. Only
    real import statements are touched (found with ast), never strings or comments.

    Parameters
    ----------
    source : bytes
        The file's content (UTF-8).
    filename : str
        Its name, for messages.
    prefix : str
        The FMU's module prefix, ``qfmi_<Name>_<hash8>_``.
    renames : dict of str to str, optional
        A shipped module's root name -> the name it is shipped under
        (``{"fmu_support": "fmu_support3"}`` for FMI 3: ``from <prefix>fmu_support3 import``).

    Returns
    -------
    bytes
        The rewritten file.

    Raises
    ------
    BuildError
        If the file has a syntax error, or imports a shipped module in a form that cannot be
        rewritten (several modules in one statement, ``import quadmodel.sub`` without ``as``).
    """
    renames = renames or {}
    text = source.decode("utf-8")
    try:
        tree = ast.parse(text, filename=filename)
    except SyntaxError as error:
        raise BuildError(f"{filename}: syntax error: {error}") from None
    lines = text.splitlines(keepends=True)
    column = _column
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and _shipped_root(node.module):
            line = lines[node.lineno - 1]
            lines[node.lineno - 1] = _replace_from(line, column(line, node.col_offset), node.module, prefix,
                                                   _renamed(node.module, renames))
        elif isinstance(node, ast.Import) and any(_shipped_root(alias.name) for alias in node.names):
            if len(node.names) != 1 or node.end_lineno != node.lineno:
                raise BuildError(f"{filename}:{node.lineno}: import {' / '.join(SHIPPED_MODULES)} "
                                 "in a statement of its own")
            alias = node.names[0]
            if "." in alias.name and alias.asname is None:
                raise BuildError(f"{filename}:{node.lineno}: write `from {alias.name.rsplit('.', 1)[0]} import "
                                 f"{alias.name.rsplit('.', 1)[1]}` or `import {alias.name} as NAME`")
            line = lines[node.lineno - 1]
            start, end = column(line, node.col_offset), column(line, node.end_col_offset)
            statement = f"import {prefix}{_renamed(alias.name, renames)} as {alias.asname or alias.name}"
            lines[node.lineno - 1] = line[:start] + statement + line[end:]
    return "".join(lines).encode("utf-8")


def _column(line: str, offset: int) -> int:
    """The character column of an ast offset (which counts UTF-8 bytes) in ``line``."""
    return len(line.encode("utf-8")[:offset].decode("utf-8"))


def _shipped_root(module: str | None) -> bool:
    return module is not None and module.split(".")[0] in SHIPPED_MODULES


def _renamed(module: str, renames: dict[str, str]) -> str:
    root, dot, rest = module.partition(".")
    return renames.get(root, root) + dot + rest


def _replace_from(line: str, col: int, module: str, prefix: str, shipped_as: str | None = None) -> str:
    pattern = re.compile(r"from\s+" + re.escape(module) + r"\b")
    head, tail = line[:col], line[col:]
    new_tail, count = pattern.subn(f"from {prefix}{shipped_as or module}", tail, count=1)
    if count != 1:
        raise BuildError(f"cannot rewrite the import of {module!r} in: {line.strip()}")
    return head + new_tail


def model_class_name(script: Path) -> str:
    """The name of the one class in ``script`` whose bases name QuadFmuSlave.

    Parameters
    ----------
    script : pathlib.Path
        A block script.

    Returns
    -------
    str
        The class name (the FMU's default model name).

    Raises
    ------
    BuildError
        If the script defines no such class or more than one.
    """
    tree = ast.parse(script.read_text(encoding="utf-8"), filename=str(script))
    names = [node.name for node in tree.body if isinstance(node, ast.ClassDef)
             and any(getattr(base, "id", getattr(base, "attr", None)) == "QuadFmuSlave" for base in node.bases)]
    if len(names) != 1:
        raise BuildError(f"{show(script)}: expected one class derived from QuadFmuSlave, found {names or 'none'}")
    return names[0]
