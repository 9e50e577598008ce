"""Build the project's FMUs into ``build/fmus/`` (FMI 2.0 co-simulation, pythonfmu 0.7) or,
with ``--fmi 3``, into ``build/fmus3/`` (FMI 3.0 co-simulation, pythonfmu3 0.3).

Usage::

    python build_fmus.py [--only NAME ...] [--out DIR] [--fmi 2|3] [--validate] [--list]

Each FMU of :data:`FMU_NAMES` whose script exists is built; the others are reported as
skipped. From Python: :func:`build` builds unconditionally, :func:`ensure_built` rebuilds
only what changed since the last build (the orchestrator calls it before a run), and
:func:`build_fmu` builds one FMU from any script (the tests use it with fixture scripts).

The packaging is done here rather than by ``pythonfmu build``, for these reasons:

- Unique module names. pythonfmu puts each FMU's ``resources/`` first on ``sys.path`` and
  imports by name, so in one process the first loaded ``quadmodel`` would serve every FMU.
  Here the script, ``fmu_support.py``, ``fmu_block.py`` (the FMI-independent core of its
  base class) and the ``quadmodel`` package are shipped as ``qfmi_<Name>_<hash8>_<module>``,
  where hash8 is a content hash of those sources, and the ``quadmodel`` / ``fmu_support`` /
  ``fmu_block`` imports in the shipped files are rewritten to match.
- A complete modelDescription.xml: units with SI base-unit exponents, ModelStructure with
  output dependencies (none without direct feedthrough; with it the block's
  ``OUTPUT_DEPENDENCIES`` where it declares them, e.g. one channel each, else all inputs) and
  InitialUnknowns, the capability flags this project's FMUs honour
  (needsExecutionTool="false", FMU state get/set/serialize "true").
- Reproducible bytes: the GUID is derived from the content, generationDateAndTime comes
  from ``SOURCE_DATE_EPOCH`` or the commit time of git HEAD, and the zip has sorted entries
  with fixed timestamps, so two builds of the same sources are byte-identical.

The FMU layout follows pythonfmu's own builder: ``binaries/<platform>/<modelIdentifier>``
(pythonfmu's linux64 and win64 wrappers), ``resources/pythonfmu/`` (pythonfmu's Python
files), ``resources/slavemodule.txt`` (the script's module name), and the shipped sources.

FMI 3.0 (``fmi=3``): the same scripts, unchanged. ``fmus/fmu_support3.py`` (the FMI 3.0
twin of ``fmu_support.py``, on pythonfmu3) is shipped as ``<prefix>fmu_support3`` and the
scripts' ``from fmu_support import`` is rewritten to it; ``fmu_block.py`` is shipped as
``<prefix>fmu_block`` as for FMI 2.0 (the prefix differs, the sources do). pythonfmu3's wrapper finds the
model class by a ``class X(... Fmi3Slave ...):`` line in the module named by
``slavemodule.txt``, which a block script does not have (its class derives from
QuadFmuSlave); so a generated entry module ``<prefix>fmi3_entry.py`` defines
``class <Name>(<the script's class>, Fmi3Slave)`` and slavemodule.txt names it. The layout
is pythonfmu3's: ``binaries/x86_64-linux``, ``binaries/x86_64-windows``,
``resources/pythonfmu3/``. modelDescription.xml is completed as for FMI 2.0 (the
independent variable ``time``, UnitDefinitions, Output dependencies, InitialUnknown,
capability flags, exact start values, reproducible instantiationToken).
"""
from __future__ import annotations

import argparse
import ast
import contextlib
import datetime
import hashlib
import importlib
import importlib.util
import inspect
import io
import json
import os
import re
import subprocess
import sys
import tempfile
import tomllib
import traceback
import uuid
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent
FMUS_DIR = REPO_ROOT / "fmus"
QUADMODEL_DIR = FMUS_DIR / "quadmodel"
SUPPORT_FILE = FMUS_DIR / "fmu_support.py"
SUPPORT_FILE3 = FMUS_DIR / "fmu_support3.py"
#: The FMI-version-independent core both support modules import (``from fmu_block import``).
BLOCK_FILE = FMUS_DIR / "fmu_block.py"
BLOCK_MODULE = "fmu_block"
DEFAULT_OUT = REPO_ROOT / "build" / "fmus"
DEFAULT_OUT3 = REPO_ROOT / "build" / "fmus3"

#: FMU name (= model class name and modelIdentifier) -> the script that defines it.
FMU_NAMES: dict[str, Path] = {
    "Quadrotor": FMUS_DIR / "quadrotor.py",
    "Controller": FMUS_DIR / "controller.py",
    "Trajectory": FMUS_DIR / "trajectory.py",
    "Saturation": FMUS_DIR / "saturation.py",
    "ActuatorLag": FMUS_DIR / "actuator_lag.py",
    "Wind": FMUS_DIR / "wind.py",
    "Sensor": FMUS_DIR / "sensor.py",
}

SUPPORTED_FMI_VERSIONS = (2, 3)
PYTHONFMU_SERIES = "0.7."
PYTHONFMU3_SERIES = "0.3."
MANIFEST_NAME = "manifest.json"
README_NAME = "README.txt"
LOCK_NAME = ".build.lock"

# The module names the FMU scripts (quadmodel, fmu_support) and the support modules
# (quadmodel, fmu_block) import by (docs/CONTRACTS.md); shipped renamed.
SHIPPED_MODULES = ("quadmodel", "fmu_support", BLOCK_MODULE)

# Used when neither SOURCE_DATE_EPOCH nor a git commit time is available.
FALLBACK_EPOCH = 946684800  # 2000-01-01T00:00:00Z
ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "quadrotor-fmi/fmu")

# SI base-unit exponents of the unit symbols a unit string may combine ("kg.m2", "m/s2").
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_SYMBOLS: dict[str, dict[str, int]] = {
    "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "A": {"A": 1}, "K": {"K": 1},
    "mol": {"mol": 1}, "cd": {"cd": 1}, "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Hz": {"s": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "Pa": {"kg": 1, "m": -1, "s": -2},
}
_FACTOR = re.compile(r"([A-Za-z]+)(-?\d+)?")


from orchestrator.errors import BuildError  # noqa: E402  (the project's one error hierarchy)


@dataclass(frozen=True)
class _Flavour:
    """What differs between the FMI 2.0 and the FMI 3.0 builds."""

    fmi: int
    package: str              # the FMU-export package, shipped in resources/
    series: str               # its supported version series
    support: Path             # the support module of fmus/
    support_module: str       # its shipped name (before the prefix)
    default_out: Path


_FLAVOURS = {
    2: _Flavour(2, "pythonfmu", PYTHONFMU_SERIES, SUPPORT_FILE, "fmu_support", DEFAULT_OUT),
    3: _Flavour(3, "pythonfmu3", PYTHONFMU3_SERIES, SUPPORT_FILE3, "fmu_support3", DEFAULT_OUT3),
}


def default_out(fmi: int = 2) -> Path:
    """The default output folder of FMI version ``fmi``: build/fmus (2) or build/fmus3 (3)."""
    _check_fmi(fmi)
    return _FLAVOURS[fmi].default_out


# ---------------------------------------------------------------------------- public API
def build(names: Iterable[str] | None = None, out: str | Path | None = None, fmi: int = 2) -> list[Path]:
    """Build FMUs into ``out`` (default :func:`default_out` of ``fmi``) and return their paths.

    Args:
        names: FMU names of :data:`FMU_NAMES` (case-insensitive). None builds every FMU whose
            script exists and skips the others; a name given explicitly whose script does not
            exist is an error.
        out: output folder, created if needed.
        fmi: FMI major version: 2 (pythonfmu) or 3 (pythonfmu3).

    Raises:
        BuildError: unknown name, missing script, unsupported FMI version, missing pythonfmu,
            or a script that cannot be packaged (the message says which and why).
    """
    return list(_build_many(names, out, fmi, reuse=False).values())


def ensure_built(out: str | Path | None = None, names: Iterable[str] | None = None,
                 fmi: int = 2) -> dict[str, Path]:
    """Build what is missing or out of date in ``out`` and return ``{name: FMU path}``.

    An FMU is up to date when the manifest records the same hash of its inputs (its script,
    ``fmu_support.py`` or ``fmu_support3.py``, ``fmu_block.py``, the ``quadmodel`` package, this file, the
    project and pythonfmu/pythonfmu3 versions) and the FMU file still has the recorded
    content. FMUs whose script does not exist yet are left out of the result. Cheap when
    nothing changed (hashing only). A new commit alone does not make an FMU out of date (its
    generationDateAndTime stays that of the commit it was built at). ``out`` defaults to
    :func:`default_out` of ``fmi``.
    """
    return _build_many(names, out, fmi, reuse=True)


def is_up_to_date(out: str | Path | None = None, names: Iterable[str] | None = None, fmi: int = 2) -> bool:
    """True when every FMU whose script exists is built in ``out`` from its current inputs."""
    out = Path(out) if out is not None else default_out(fmi)
    manifest = _read_manifest(out)
    return all(_is_current(manifest, out, name, _inputs_hash(name, FMU_NAMES[name], fmi))
               for name in _select(names, require_sources=False)[0])


def available() -> dict[str, bool]:
    """``{name: whether its script exists}`` for every name of :data:`FMU_NAMES`."""
    return {name: script.is_file() for name, script in FMU_NAMES.items()}


def build_fmu(script: str | Path, out: str | Path, *, model_name: str | None = None,
              quadmodel: str | Path | None = QUADMODEL_DIR, support: str | Path | None = None,
              fmi: int = 2) -> Path:
    """Package one FMU script into ``out/<model_name>.fmu`` and return its path.

    Args:
        script: the FMU script; it defines one class derived from ``fmu_support.QuadFmuSlave``
            and imports only ``from quadmodel ...`` / ``from fmu_support ...``.
        out: output folder, created if needed.
        model_name: the model class name (= modelIdentifier and file name); by default the
            class of the script that derives from QuadFmuSlave.
        quadmodel: the ``quadmodel`` package folder to ship (None ships none).
        support: the support module to ship (default ``fmus/fmu_support.py`` for FMI 2,
            ``fmus/fmu_support3.py`` for FMI 3).
        fmi: FMI major version: 2 (pythonfmu) or 3 (pythonfmu3).
    """
    _check_fmi(fmi)
    flavour = _FLAVOURS[fmi]
    package = _require_package(flavour)
    script = Path(script).resolve()
    out = Path(out)
    model_name = model_name or _model_class_name(script)
    support = Path(support) if support is not None else flavour.support
    sources = _collect_sources(script, support, Path(quadmodel) if quadmodel is not None else None, flavour)
    prefix = f"qfmi_{model_name}_{_sources_hash(sources)[:8]}_"
    renames = {"fmu_support": flavour.support_module}
    resources = {prefix + arcname: _rewrite_imports(data, arcname, prefix, renames) if arcname.endswith(".py")
                 else data for arcname, data in sources}
    script_module = prefix + script.stem
    if fmi == 3:
        entry_module = prefix + "fmi3_entry"
        resources[entry_module + ".py"] = _fmi3_entry(script_module, _model_class_name(script), model_name)
        script_module = entry_module
    resources["slavemodule.txt"] = script_module.encode()
    package_dir = _installed_package_dir(package)
    for path in sorted(package_dir.glob("*.py")):
        resources[f"{flavour.package}/{path.name}"] = path.read_bytes()

    instance = _instantiate(resources, prefix, script_module, model_name, script, flavour)
    entries = {f"resources/{name}": data for name, data in resources.items()}
    binaries = [path for path in sorted((package_dir / "resources" / "binaries").rglob("*"))
                if path.suffix in (".so", ".dll", ".dylib")]
    if not binaries:
        raise BuildError(f"{flavour.package} at {package_dir} has no binaries under resources/binaries: "
                         "reinstall it (pip install --force-reinstall -e .)")
    for path in binaries:
        entries[f"binaries/{path.parent.name}/{model_name}{path.suffix}"] = path.read_bytes()
    if fmi == 3:
        root = _model_description3(instance, model_name, script)
        token = "instantiationToken"
    else:
        root = _model_description(instance, model_name, script)
        token = "guid"
    entries["modelDescription.xml"] = _xml_bytes(root)
    root.set(token, "{%s}" % uuid.uuid5(GUID_NAMESPACE, _entries_hash(entries)))
    entries["modelDescription.xml"] = _xml_bytes(root)

    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{model_name}.fmu"
    _write_atomically(target, _zip_bytes(entries))
    return target


# ---------------------------------------------------------------------------- many FMUs
def _build_many(names: Iterable[str] | None, out: str | Path | None, fmi: int, reuse: bool) -> dict[str, Path]:
    _check_fmi(fmi)
    out = Path(out) if out is not None else _FLAVOURS[fmi].default_out
    present, _ = _select(names, require_sources=names is not None)
    built: dict[str, Path] = {}
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        manifest = _read_manifest(out)
        for name in present:
            inputs = _inputs_hash(name, FMU_NAMES[name], fmi)
            if reuse and _is_current(manifest, out, name, inputs):
                built[name] = out / manifest[name]["file"]
                continue
            path = build_fmu(FMU_NAMES[name], out, model_name=name, fmi=fmi)
            manifest[name] = {
                "file": path.name,
                "script": _show(FMU_NAMES[name]),
                "inputs_sha256": inputs,
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            }
            built[name] = path
        _write_manifest(out, manifest, fmi)
    return built


def _select(names: Iterable[str] | None, require_sources: bool) -> tuple[list[str], list[str]]:
    """Split the requested FMU names into (script present, script missing), in registry order."""
    if names is None:
        wanted = list(FMU_NAMES)
    else:
        by_lower = {name.lower(): name for name in FMU_NAMES}
        wanted, unknown = [], []
        for name in names:
            (wanted if name.lower() in by_lower else unknown).append(by_lower.get(name.lower(), name))
        if unknown:
            raise BuildError(f"unknown FMU name(s): {', '.join(unknown)}; known names: {', '.join(FMU_NAMES)}")
    present = [name for name in FMU_NAMES if name in wanted and FMU_NAMES[name].is_file()]
    missing = [name for name in FMU_NAMES if name in wanted and name not in present]
    if require_sources and missing:
        raise BuildError("; ".join(f"{name}: its script {_show(FMU_NAMES[name])} does not exist yet"
                                   for name in missing))
    return present, missing


def _inputs_hash(name: str, script: Path, fmi: int) -> str:
    flavour = _FLAVOURS[fmi]
    digest = hashlib.sha256()
    for part in (name, str(fmi), _project_version(), _package_version(flavour.package)):
        digest.update(part.encode() + b"\0")
    digest.update(Path(__file__).read_bytes())
    digest.update(_sources_hash(_collect_sources(script, flavour.support, QUADMODEL_DIR, flavour)).encode())
    return digest.hexdigest()


def _is_current(manifest: dict, out: Path, name: str, inputs: str) -> bool:
    entry = manifest.get(name)
    if not entry or entry.get("inputs_sha256") != inputs:
        return False
    path = out / entry["file"]
    return path.is_file() and hashlib.sha256(path.read_bytes()).hexdigest() == entry.get("sha256")


def _read_manifest(out: Path) -> dict:
    try:
        data = json.loads((out / MANIFEST_NAME).read_text())
    except (OSError, ValueError):
        return {}
    return data.get("fmus", {}) if isinstance(data, dict) else {}


def _write_manifest(out: Path, fmus: dict, fmi: int = 2) -> None:
    manifest = {"generator": "build_fmus.py (quadrotor-fmi)", "fmi": fmi, "fmus": fmus}
    _write_atomically(out / MANIFEST_NAME, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
    _write_atomically(out / README_NAME, _readme(fmus, fmi).encode())


def _readme(fmus: dict, fmi: int = 2) -> str:
    flavour = _FLAVOURS[fmi]
    lines = [
        "This folder holds the FMUs of quadrotor-fmi, built by build_fmus.py from the sources in fmus/.",
        f"It is generated: do not edit; `python build_fmus.py --fmi {fmi}` rebuilds it (see --help).",
        "",
        f"Each <Name>.fmu is an FMI {fmi}.0 co-simulation FMU made with {flavour.package} "
        f"{flavour.series}x. It runs in the",
        f"Python that loads it ({'fmpy, libcosimpy, ecospy' if fmi == 2 else 'fmpy'} in-process), or, in a "
        "non-Python tool, in a",
        "preloaded libpython 3.10+ (docs/non-python-hosts.md); it needs only the Python standard",
        "library. Its Python sources are shipped under module names unique to the FMU and",
        "its sources (qfmi_<Name>_<hash8>_*), so FMUs built from different versions of the",
        "model package can run in one process.",
        "",
        f"{MANIFEST_NAME}: for each FMU its script, the hash of its build inputs and of the file;",
        "build_fmus.ensure_built() uses it to rebuild only what changed.",
        f"{LOCK_NAME}: lock file that keeps concurrent builds from interleaving.",
        "",
        "FMUs:",
    ]
    lines += [f"  {entry['file']:<18} from {entry['script']}" for _, entry in sorted(fmus.items())]
    return "\n".join(lines) + "\n"


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` (no-op where fcntl does not exist)."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(out / LOCK_NAME, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


# ---------------------------------------------------------------------------- sources
def _collect_sources(script: Path, support: Path, quadmodel: Path | None,
                     flavour: _Flavour | None = None) -> list[tuple[str, bytes]]:
    """The shipped sources as sorted ``(name relative to resources/, bytes)`` before renaming:
    the script, the support module, ``fmu_block.py`` and the ``quadmodel`` package."""
    support_name = (flavour or _FLAVOURS[2]).support_module + ".py"
    sources = [(script.name, script.read_bytes()), (support_name, support.read_bytes()),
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


def _sources_hash(sources: Sequence[tuple[str, bytes]]) -> str:
    digest = hashlib.sha256()
    for name, data in sources:
        digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    return digest.hexdigest()


def _rewrite_imports(source: bytes, filename: str, prefix: str, renames: dict[str, str] | None = None) -> bytes:
    """Rewrite ``quadmodel`` / ``fmu_support`` / ``fmu_block`` imports of one file to the prefixed names.

    ``from quadmodel[.sub] import ...`` becomes ``from <prefix>quadmodel[.sub] import ...``;
    ``import quadmodel [as q]`` becomes ``import <prefix>quadmodel as quadmodel|q``. Only
    real import statements are touched (found with ast), never strings or comments.
    ``renames`` maps a shipped module's root name to the name it is shipped under
    (``{"fmu_support": "fmu_support3"}`` for FMI 3: ``from <prefix>fmu_support3 import``).
    """
    renames = renames or {}
    text = source.decode("utf-8")
    try:
        tree = ast.parse(text, filename=filename)
    except SyntaxError as error:
        raise BuildError(f"{filename}: syntax error: {error}") from None
    lines = text.splitlines(keepends=True)

    def column(line: str, offset: int) -> int:  # ast offsets count UTF-8 bytes
        return len(line.encode("utf-8")[:offset].decode("utf-8"))

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and _shipped_root(node.module):
            line = lines[node.lineno - 1]
            lines[node.lineno - 1] = _replace_from(line, column(line, node.col_offset), node.module, prefix,
                                                   _renamed(node.module, renames))
        elif isinstance(node, ast.Import) and any(_shipped_root(alias.name) for alias in node.names):
            if len(node.names) != 1 or node.end_lineno != node.lineno:
                raise BuildError(f"{filename}:{node.lineno}: import {_shipped_list()} in a statement of its own")
            alias = node.names[0]
            if "." in alias.name and alias.asname is None:
                raise BuildError(f"{filename}:{node.lineno}: write `from {alias.name.rsplit('.', 1)[0]} import "
                                 f"{alias.name.rsplit('.', 1)[1]}` or `import {alias.name} as NAME`")
            line = lines[node.lineno - 1]
            start, end = column(line, node.col_offset), column(line, node.end_col_offset)
            statement = f"import {prefix}{_renamed(alias.name, renames)} as {alias.asname or alias.name}"
            lines[node.lineno - 1] = line[:start] + statement + line[end:]
    return "".join(lines).encode("utf-8")


def _shipped_root(module: str | None) -> bool:
    return module is not None and module.split(".")[0] in SHIPPED_MODULES


def _renamed(module: str, renames: dict[str, str]) -> str:
    root, dot, rest = module.partition(".")
    return renames.get(root, root) + dot + rest


def _shipped_list() -> str:
    return " / ".join(SHIPPED_MODULES)


def _replace_from(line: str, col: int, module: str, prefix: str, shipped_as: str | None = None) -> str:
    pattern = re.compile(r"from\s+" + re.escape(module) + r"\b")
    head, tail = line[:col], line[col:]
    new_tail, count = pattern.subn(f"from {prefix}{shipped_as or module}", tail, count=1)
    if count != 1:
        raise BuildError(f"cannot rewrite the import of {module!r} in: {line.strip()}")
    return head + new_tail


def _model_class_name(script: Path) -> str:
    """The name of the one class in ``script`` whose bases name QuadFmuSlave."""
    tree = ast.parse(script.read_text(encoding="utf-8"), filename=str(script))
    names = [node.name for node in tree.body if isinstance(node, ast.ClassDef)
             and any(getattr(base, "id", getattr(base, "attr", None)) == "QuadFmuSlave" for base in node.bases)]
    if len(names) != 1:
        raise BuildError(f"{_show(script)}: expected one class derived from QuadFmuSlave, found {names or 'none'}")
    return names[0]


# ---------------------------------------------------------------------------- instantiation
def _instantiate(resources: dict[str, bytes], prefix: str, module_name: str, model_name: str, script: Path,
                 flavour: _Flavour | None = None):
    """Import the staged script under its shipped name and instantiate the model class.

    Like pythonfmu's builder (the XML start values are the attribute values of a fresh
    instance), but from a staging copy, and every staged module is removed from
    ``sys.modules`` again, so a later in-process load of the FMU imports its own copy.
    """
    with tempfile.TemporaryDirectory(prefix="qfmi_build_") as staging:
        staging_dir = Path(staging)
        flavour = flavour or _FLAVOURS[2]
        for name, data in resources.items():
            if name.startswith(flavour.package + "/"):
                continue  # the building interpreter's own pythonfmu(3) is used
            path = staging_dir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        sys.path.insert(0, staging)
        try:
            try:
                module = importlib.import_module(module_name)
                cls = _model_class(module, model_name, script) if flavour.fmi == 2 else \
                    _model_class3(module, model_name, script)
                instance = cls(instance_name="build", resources=staging)
            except BuildError:
                raise
            except Exception as error:
                raise BuildError(f"{_show(script)}: importing or instantiating {model_name} failed: "
                                 f"{type(error).__name__}: {error}") from error
        finally:
            sys.path.remove(staging)
            for name in [name for name in sys.modules if name.startswith(prefix)]:
                del sys.modules[name]
    return instance


def _model_class(module, model_name: str, script: Path) -> type:
    """Find the class pythonfmu's wrapper will instantiate, and check it is ``model_name``.

    The wrapper takes, among the classes in the script's namespace, the one with Fmi2Slave
    deepest in its method resolution order.
    """
    from pythonfmu import Fmi2Slave

    depth = {obj: inspect.getmro(obj).index(Fmi2Slave) for _, obj in inspect.getmembers(module, inspect.isclass)
             if issubclass(obj, Fmi2Slave) and obj is not Fmi2Slave}
    if not depth:
        raise BuildError(f"{_show(script)}: no class derived from QuadFmuSlave")
    deepest = max(depth.values())
    candidates = [cls for cls, d in depth.items() if d == deepest]
    if len(candidates) != 1:
        raise BuildError(f"{_show(script)}: ambiguous model class, {sorted(c.__name__ for c in candidates)} "
                         "are equally derived from Fmi2Slave")
    cls = candidates[0]
    if cls.__name__ != model_name:
        raise BuildError(f"{_show(script)}: defines model class {cls.__name__}, expected {model_name}")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        raise BuildError(f"{_show(script)}: {model_name} does not implement {missing}")
    support = next((base for base in inspect.getmro(cls) if base.__name__ == "QuadFmuSlave"), None)
    if support is None:
        raise BuildError(f"{_show(script)}: {model_name} must derive from fmu_support.QuadFmuSlave")
    if cls.DIRECT_FEEDTHROUGH and cls.compute_outputs is support.compute_outputs:
        raise BuildError(f"{_show(script)}: {model_name} declares DIRECT_FEEDTHROUGH but does not "
                         "implement compute_outputs()")
    return cls


def _model_class3(module, model_name: str, script: Path) -> type:
    """The FMI 3.0 entry class (see the module docstring), checked like :func:`_model_class`."""
    from pythonfmu3 import Fmi3Slave

    cls = getattr(module, model_name, None)
    if not (inspect.isclass(cls) and issubclass(cls, Fmi3Slave)):
        raise BuildError(f"{_show(script)}: the FMI 3 entry module defines no class {model_name} derived from "
                         "Fmi3Slave")
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        raise BuildError(f"{_show(script)}: {model_name} does not implement {missing}")
    support = next((base for base in inspect.getmro(cls) if base.__name__ == "QuadFmuSlave"), None)
    if support is None or not support.__module__.endswith("fmu_support3"):
        raise BuildError(f"{_show(script)}: {model_name} must derive from fmu_support.QuadFmuSlave")
    if cls.DIRECT_FEEDTHROUGH and cls.compute_outputs is support.compute_outputs:
        raise BuildError(f"{_show(script)}: {model_name} declares DIRECT_FEEDTHROUGH but does not "
                         "implement compute_outputs()")
    return cls


def _fmi3_entry(script_module: str, class_name: str, model_name: str) -> bytes:
    """The entry module of an FMI 3.0 FMU: the class pythonfmu3's wrapper instantiates."""
    return (f'"""FMI 3.0 entry point of the {model_name} FMU (generated by build_fmus.py).\n\n'
            "pythonfmu3's wrapper imports the module named in slavemodule.txt and instantiates the class\n"
            "of the first `class X(... Fmi3Slave ...):` line in its file; the block's own class derives\n"
            'from QuadFmuSlave only, so it is subclassed here, unchanged.\n"""\n'
            "from pythonfmu3 import Fmi3Slave\n\n"
            f"from {script_module} import {class_name} as _Block\n\n\n"
            f"class {model_name}(_Block, Fmi3Slave):\n"
            f'    """{model_name} as an FMI 3.0 co-simulation slave (the class of the block script)."""\n'
            ).encode()


# ---------------------------------------------------------------------------- modelDescription.xml
def _model_description(instance, model_name: str, script: Path) -> ET.Element:
    """pythonfmu's XML of ``instance``, completed (see the module docstring)."""
    root = instance.to_xml()
    attributes = dict(root.attrib)
    attributes.update(
        guid="",
        generationTool=f"quadrotor-fmi {_project_version()} (pythonfmu {_pythonfmu_version()})",
        generationDateAndTime=_generation_time(),
        variableNamingConvention="structured",
    )
    order = ("fmiVersion", "modelName", "guid", "description", "author", "version", "copyright", "license",
             "generationTool", "generationDateAndTime", "variableNamingConvention")
    root.attrib = {key: attributes[key] for key in order if key in attributes}

    cosimulation = root.find("CoSimulation")
    cosimulation.attrib = {
        "modelIdentifier": model_name,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    }

    units = dict(instance.units)
    variables = root.find("ModelVariables")
    index_of: dict[str, int] = {}
    inputs: list[int] = []
    outputs: list[int] = []
    for index, scalar in enumerate(variables.findall("ScalarVariable"), start=1):
        name = scalar.get("name")
        index_of[name] = index
        causality = scalar.get("causality")
        if causality == "input":
            inputs.append(index)
        elif causality == "output":
            outputs.append(index)
        real = scalar.find("Real")
        if real is not None:
            attrib = {}
            if name in units:
                attrib["unit"] = units[name]
            if causality == "parameter":
                attrib.update(_bounds(model_name, name, real=True))
            if "start" in real.attrib:
                attrib["start"] = repr(float(getattr(instance, name)))
            real.attrib = attrib
        integer = scalar.find("Integer")
        if integer is not None and causality == "parameter":
            integer.attrib = {**_bounds(model_name, name, real=False), **integer.attrib}
    unknown_units = set(units) - set(index_of)
    if unknown_units:
        raise BuildError(f"{_show(script)}: units recorded for undeclared variables {sorted(unknown_units)}")
    if units:
        root.insert(list(root).index(cosimulation) + 1, _unit_definitions(units, script))

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    if outputs:
        name_of = {index: name for name, index in index_of.items()}
        depends = _output_dependencies(instance, [name_of[i] for i in outputs], [name_of[i] for i in inputs],
                                       script)
        outputs_element = ET.SubElement(structure, "Outputs")
        initial_element = ET.Element("InitialUnknowns")
        for index in outputs:
            dependencies = " ".join(str(index_of[name]) for name in depends[name_of[index]])
            ET.SubElement(outputs_element, "Unknown", {"index": str(index), "dependencies": dependencies})
            # No dependencies attribute: an initial unknown may depend on every known.
            ET.SubElement(initial_element, "Unknown", {"index": str(index)})
        structure.append(initial_element)
    return root


def _model_description3(instance, model_name: str, script: Path) -> ET.Element:
    """pythonfmu3's XML of ``instance``, completed as :func:`_model_description` does for FMI 2.0."""
    root = instance.to_xml()
    cls = type(instance)
    attributes = dict(root.attrib)
    for key in ("description", "author", "version", "copyright", "license"):
        value = getattr(cls, key, None)
        if isinstance(value, str):
            attributes[key] = value
    attributes.update(
        instantiationToken="",
        generationTool=f"quadrotor-fmi {_project_version()} (pythonfmu3 {_package_version('pythonfmu3')})",
        generationDateAndTime=_generation_time(),
        variableNamingConvention="structured",
    )
    order = ("fmiVersion", "modelName", "instantiationToken", "description", "author", "version", "copyright",
             "license", "generationTool", "generationDateAndTime", "variableNamingConvention")
    root.attrib = {key: attributes[key] for key in order if key in attributes}

    cosimulation = root.find("CoSimulation")
    cosimulation.attrib = {
        "modelIdentifier": model_name,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "hasEventMode": "false",
    }

    units = dict(instance.variable_units)
    variables = root.find("ModelVariables")
    inputs: list[str] = []
    outputs: list[str] = []
    declared = set()
    for variable in variables:
        name, vr = variable.get("name"), variable.get("valueReference")
        declared.add(name)
        causality = variable.get("causality")
        if causality == "input":
            inputs.append(vr)
        elif causality == "output":
            outputs.append(vr)
        attrib = {key: variable.get(key) for key in ("name", "valueReference", "description", "causality",
                                                     "variability", "initial") if variable.get(key) is not None}
        if variable.tag == "Float64":
            if name in units:
                attrib["unit"] = units[name]
            if causality == "parameter":
                attrib.update(_bounds(model_name, name, real=True))
            if variable.get("start") is not None:
                attrib["start"] = repr(float(getattr(instance, name)))
        else:
            if causality == "parameter" and variable.tag == "Int32":
                attrib.update(_bounds(model_name, name, real=False))
            if variable.get("start") is not None:
                attrib["start"] = str(int(getattr(instance, name)))
        variable.attrib = attrib
    unknown_units = set(units) - declared
    if unknown_units:
        raise BuildError(f"{_show(script)}: units recorded for undeclared variables {sorted(unknown_units)}")
    old_definitions = root.find("UnitDefinitions")
    if old_definitions is not None:
        root.remove(old_definitions)
    if units:
        root.insert(list(root).index(cosimulation) + 1, _unit_definitions(units, script))

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    name_of = {variable.get("valueReference"): variable.get("name") for variable in variables}
    vr_of = {name: vr for vr, name in name_of.items()}
    depends = _output_dependencies(instance, [name_of[vr] for vr in outputs], [name_of[vr] for vr in inputs], script)
    for vr in outputs:
        dependencies = " ".join(vr_of[name] for name in depends[name_of[vr]])
        ET.SubElement(structure, "Output", {"valueReference": vr, "dependencies": dependencies})
    for vr in outputs:
        # No dependencies attribute: an initial unknown may depend on every known.
        ET.SubElement(structure, "InitialUnknown", {"valueReference": vr})
    return root


def _domains() -> dict:
    """``quadmodel.parameters`` (DOMAINS, fmi_bounds), loaded from fmus/quadmodel by path."""
    global _PARAMETERS
    if _PARAMETERS is None:
        spec = importlib.util.spec_from_file_location("_quadrotor_fmi_parameters", QUADMODEL_DIR / "parameters.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _PARAMETERS = module
    return _PARAMETERS


_PARAMETERS = None


def _bounds(model_name: str, name: str, real: bool) -> dict[str, str]:
    """The ``min`` / ``max`` attributes of parameter ``name`` of FMU ``model_name`` from
    ``quadmodel.parameters.DOMAINS`` (none for an FMU or parameter it does not list)."""
    parameters = _domains()
    domain = parameters.DOMAINS.get(model_name, {}).get(name)
    if domain is None:
        return {}
    low, high = parameters.fmi_bounds(domain)
    text = (lambda v: repr(float(v))) if real else (lambda v: str(int(v)))
    bounds = {}
    if low is not None:
        bounds["min"] = text(low)
    if high is not None:
        bounds["max"] = text(high)
    return bounds


def _output_dependencies(instance, outputs: list[str], inputs: list[str], script: Path) -> dict[str, list[str]]:
    """The inputs each output depends on directly (ModelStructure ``dependencies``).

    Without direct feedthrough: none. With it: ``OUTPUT_DEPENDENCIES`` of the block
    (``{output: (input, ...)}``, e.g. ``f1 -> (f1_in,)`` for a block that passes each signal
    through on its own channel) where it declares one, else every input.
    """
    if not instance.DIRECT_FEEDTHROUGH:
        return {name: [] for name in outputs}
    declared = getattr(type(instance), "OUTPUT_DEPENDENCIES", None)
    if declared is None:
        return {name: list(inputs) for name in outputs}
    unknown = sorted(set(declared) - set(outputs)) + sorted({i for deps in declared.values() for i in deps} - set(inputs))
    missing = sorted(set(outputs) - set(declared))
    if unknown or missing:
        raise BuildError(f"{_show(script)}: OUTPUT_DEPENDENCIES names unknown variables {unknown}"
                         f" or leaves outputs out {missing}")
    return {name: [i for i in inputs if i in declared[name]] for name in outputs}


def _unit_definitions(units: dict[str, str], script) -> ET.Element:
    """<UnitDefinitions> with the SI base-unit exponents of every unit in ``units`` (variable -> unit)."""
    definitions = ET.Element("UnitDefinitions")
    for unit in sorted(set(units.values())):
        try:
            exponents = _base_unit_exponents(unit)
        except ValueError as error:
            users = sorted(name for name, u in units.items() if u == unit)
            raise BuildError(f"{_show(script)}: variable(s) {', '.join(users)}: {error}") from None
        element = ET.SubElement(definitions, "Unit", {"name": unit})
        ET.SubElement(element, "BaseUnit", {key: str(exponents[key]) for key in _BASE_UNITS if key in exponents})
    return definitions


def _base_unit_exponents(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit string such as ``"m/s2"``, ``"N.m.s"`` or ``"1/s"``.

    Grammar: ``numerator[/denominator]``, each a ``.``-separated product of symbols with an
    optional integer exponent (``m2``, ``s-1``); the numerator may be ``1``.
    """
    numerator, _, denominator = unit.partition("/")
    if "/" in denominator:
        raise ValueError(f"unit {unit!r} has more than one '/'")
    exponents: dict[str, int] = {}
    for part, sign in ((numerator, 1), (denominator, -1)):
        if sign == -1 and not denominator:
            continue
        if part == "1" and sign == 1:
            continue
        for factor in part.split("."):
            match = _FACTOR.fullmatch(factor)
            if match is None or match.group(1) not in _SYMBOLS:
                raise ValueError(f"unit {unit!r}: cannot read {factor!r} (known symbols: {', '.join(_SYMBOLS)})")
            power = int(match.group(2) or 1) * sign
            for base, exponent in _SYMBOLS[match.group(1)].items():
                exponents[base] = exponents.get(base, 0) + exponent * power
    return {base: exponent for base, exponent in exponents.items() if exponent}


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8",
                                                                     xml_declaration=False) + b"\n"


def _generation_time() -> str:
    """ISO 8601 UTC time from SOURCE_DATE_EPOCH, else git HEAD's commit time, else a fixed date."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    seconds = int(epoch) if epoch and epoch.strip().isdigit() else None
    if seconds is None:
        try:
            result = subprocess.run(["git", "-C", str(REPO_ROOT), "log", "-1", "--format=%ct", "HEAD"],
                                    capture_output=True, text=True, timeout=10, check=False)
            if result.returncode == 0 and result.stdout.strip().isdigit():
                seconds = int(result.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            pass
    if seconds is None:
        seconds = FALLBACK_EPOCH
    stamp = datetime.datetime.fromtimestamp(seconds, tz=datetime.timezone.utc)
    return stamp.strftime("%Y-%m-%dT%H:%M:%SZ")


# ---------------------------------------------------------------------------- zip
def _entries_hash(entries: dict[str, bytes]) -> str:
    return _sources_hash(sorted(entries.items()))


def _zip_bytes(entries: dict[str, bytes]) -> bytes:
    """A zip of ``entries`` that depends on nothing but their names and contents."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the building platform
            info.external_attr = 0o644 << 16
            archive.writestr(info, entries[name], compresslevel=9)
    return buffer.getvalue()


def _write_atomically(target: Path, data: bytes) -> None:
    """Write via a temporary file and rename, so readers never see a partial file."""
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


# ---------------------------------------------------------------------------- environment
def _check_fmi(fmi: int) -> None:
    if fmi not in SUPPORTED_FMI_VERSIONS:
        raise BuildError(f"FMI {fmi} is not supported: FMI 2.0 (--fmi 2, pythonfmu) and FMI 3.0 "
                         "(--fmi 3, pythonfmu3) co-simulation FMUs are built")


def _require_package(flavour: _Flavour):
    """The FMU-export package of ``flavour`` (pythonfmu or pythonfmu3), checked."""
    if flavour.fmi == 2:
        return _require_pythonfmu()
    try:
        import pythonfmu3
    except ImportError:
        raise BuildError("pythonfmu3 is not installed; the FMI 3.0 FMUs are built with it: "
                         "pip install 'pythonfmu3==0.3.*' (or pip install -e . in the repository)") from None
    if not pythonfmu3.__version__.startswith(PYTHONFMU3_SERIES):
        raise BuildError(f"pythonfmu3 {pythonfmu3.__version__} is installed, but the FMI 3.0 FMUs need pythonfmu3 "
                         f"{PYTHONFMU3_SERIES}x (its wrapper's status handling is what fmu_support3 relies on)")
    return pythonfmu3


def _installed_package_dir(package) -> Path:
    """The installed folder of pythonfmu / pythonfmu3, with its binaries.

    Not ``package.__file__``: in a process that has run one of these FMUs, the imported module
    may be the copy an FMU ships in its resources/ (pythonfmu puts that folder first on
    sys.path), which has no binaries; an FMU built from it would not load.
    """
    from importlib import metadata
    try:
        folder = Path(metadata.distribution(package.__name__).locate_file(package.__name__))
        if (folder / "__init__.py").exists():
            return folder
    except metadata.PackageNotFoundError:
        pass
    return Path(package.__file__).parent


def _require_pythonfmu():
    try:
        import pythonfmu
    except ImportError:
        raise BuildError("pythonfmu is not installed; the FMUs are built with it: "
                         "pip install 'pythonfmu==0.7.*' (or pip install -e . in the repository)") from None
    if not pythonfmu.__version__.startswith(PYTHONFMU_SERIES):
        raise BuildError(f"pythonfmu {pythonfmu.__version__} is installed, but the FMUs need pythonfmu "
                         f"{PYTHONFMU_SERIES}x (its wrapper's status handling is what fmu_support relies on)")
    return pythonfmu


def _pythonfmu_version() -> str:
    return _package_version("pythonfmu")


def _package_version(package: str) -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version
        return version(package)
    except (ImportError, PackageNotFoundError):
        return "missing"


def _project_version() -> str:
    try:
        with open(REPO_ROOT / "pyproject.toml", "rb") as stream:
            return str(tomllib.load(stream)["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "0+unknown"


def _show(path: Path) -> str:
    """``path`` relative to the repository when inside it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="build_fmus.py",
        description="Build the quadrotor-fmi FMUs from the scripts in fmus/: FMI 2.0 co-simulation, made with "
                    "pythonfmu 0.7 (--fmi 2, the default), or FMI 3.0 co-simulation, made with pythonfmu3 0.3 "
                    "(--fmi 3). FMUs whose script does not exist yet are skipped.",
        epilog="FMUs: " + ", ".join(f"{name} ({_show(path)})" for name, path in FMU_NAMES.items())
               + ". Set SOURCE_DATE_EPOCH to fix generationDateAndTime (default: commit time of git HEAD).",
    )
    parser.add_argument("--only", nargs="+", action="extend", metavar="NAME",
                        help="build only these FMUs (names as listed below, case-insensitive)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help=f"output folder (default: {_show(DEFAULT_OUT)} for FMI 2, {_show(DEFAULT_OUT3)} "
                             "for FMI 3)")
    parser.add_argument("--fmi", type=int, default=2, metavar="VERSION",
                        help="FMI major version of the FMUs: 2 (default) or 3")
    parser.add_argument("--validate", action="store_true",
                        help="check every built FMU with fmpy.validation.validate_fmu (needs fmpy)")
    parser.add_argument("--list", action="store_true", help="list the FMU names and whether their script exists")
    return parser


def _check_out(out: Path | None) -> None:
    """BuildError if ``--out`` (or a folder above it) is a file."""
    if out is None:
        return
    for folder in (out, *out.parents):
        if folder.exists() and not folder.is_dir():
            raise BuildError(f"--out {out}: {folder} is a file, not a folder")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point; returns the exit status (2: bad arguments, 1: build failed)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.list:
        for name, present in available().items():
            print(f"{name:<12} {_show(FMU_NAMES[name]):<24} {'present' if present else 'missing'}")
        return 0
    try:
        _check_fmi(args.fmi)
        _select(args.only, require_sources=False)
        _check_out(args.out)
    except BuildError as error:
        parser.error(str(error))
    if args.validate:
        try:
            from fmpy.validation import validate_fmu
        except ImportError:
            print("error: --validate needs fmpy: pip install fmpy", file=sys.stderr)
            return 1
    try:
        _, missing = _select(args.only, require_sources=args.only is not None)
        for name in missing:
            print(f"skipped {name}: {_show(FMU_NAMES[name])} does not exist yet")
        built = build(args.only, args.out, args.fmi)
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        if error.__cause__ is not None:
            traceback.print_exception(error.__cause__, file=sys.stderr)
        return 1
    except OSError as error:
        print(f"error: cannot write the FMUs: {error.strerror or error}"
              + (f" ({error.filename})" if error.filename else ""), file=sys.stderr)
        return 1
    status = 0
    for path in built:
        print(f"built {_show(path)} ({path.stat().st_size // 1024} kB)")
        if args.validate:
            problems = validate_fmu(str(path))
            for problem in problems:
                print(f"  problem: {problem}")
            status = status or (1 if problems else 0)
    if not built:
        print("nothing built: no FMU script exists yet")
    return status


if __name__ == "__main__":
    sys.exit(main())
