"""Building many FMUs, and rebuilding only what changed: ``build``, ``ensure_built``.

An output folder holds the FMUs, a ``manifest.json`` (for each FMU its script, the hash of
its build inputs and the hash of the file), a ``README.txt`` saying what the folder is, and
a ``.build.lock`` that keeps concurrent builds from interleaving.
"""
from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from ..core import fmi_metadata
from ..core.atomic import BUILD_LOCK_NAME, build_lock
from ..core.errors import BuildError
from . import locations
from . import native as native_build
from .archive import write_atomically
from .locations import QUADMODEL_DIR, project_version, show
from .package import build_fmu
from .sources import collect_sources, sources_hash
from .toolchain import FLAVOURS, check_fmi, package_version

__all__ = ["MANIFEST_NAME", "README_NAME", "LOCK_NAME", "build", "ensure_built", "is_up_to_date", "available",
           "select", "default_folder"]

MANIFEST_NAME = "manifest.json"
README_NAME = "README.txt"
LOCK_NAME = BUILD_LOCK_NAME


def build(names: Iterable[str] | None = None, out: str | Path | None = None, fmi: int = 2,
          native: bool = False) -> list[Path]:
    """Build FMUs unconditionally.

    Parameters
    ----------
    names : iterable of str, optional
        FMU names of ``FMU_NAMES`` (case-insensitive). None builds every FMU whose script
        exists and skips the others; a name given explicitly whose script does not exist is
        an error.
    out : str or pathlib.Path, optional
        Output folder, created if needed (default: ``default_out(fmi)``).
    fmi : int, optional
        FMI major version: 2 (pythonfmu, default) or 3 (pythonfmu3).
    native : bool, optional
        Build the native FMUs (C, :mod:`orchestrator.fmubuild.native`; default folder
        ``build/fmus-native`` / ``build/fmus3-native``) instead of the pythonfmu ones.

    Returns
    -------
    list of pathlib.Path
        The built FMUs, in the order of ``FMU_NAMES``.

    Raises
    ------
    BuildError
        Unknown name, missing script, unsupported FMI version, missing pythonfmu, or a script
        that cannot be packaged (the message says which and why); for ``native`` also no C
        compiler (:class:`orchestrator.fmubuild.native.NoCompilerError`) or no C code.
    """
    return list(_build_many(names, out, fmi, reuse=False, native=native).values())


def ensure_built(out: str | Path | None = None, names: Iterable[str] | None = None,
                 fmi: int = 2, native: bool = False) -> dict[str, Path]:
    """Build what is missing or out of date.

    An FMU is up to date when the manifest records the same hash of its inputs (its script,
    ``fmu_support.py`` or ``fmu_support3.py``, ``fmu_block.py``, the ``quadmodel`` package,
    the builder's own modules, the project and pythonfmu/pythonfmu3 versions) and the FMU
    file still has the recorded content. Cheap when nothing changed (hashing only). A new
    commit alone does not make an FMU out of date (its generationDateAndTime stays that of
    the commit it was built at).

    Parameters
    ----------
    out : str or pathlib.Path, optional
        Output folder (default: ``default_out(fmi)``).
    names : iterable of str, optional
        FMU names (case-insensitive); None: every FMU whose script exists.
    fmi : int, optional
        FMI major version, 2 (default) or 3.
    native : bool, optional
        The native FMUs (as for :func:`build`; their hash also covers ``fmus/native/`` and
        the C compiler's version).

    Returns
    -------
    dict of str to pathlib.Path
        FMU name -> FMU file; FMUs whose script does not exist yet are left out.

    Raises
    ------
    BuildError
        As :func:`build`.
    """
    return _build_many(names, out, fmi, reuse=True, native=native)


def is_up_to_date(out: str | Path | None = None, names: Iterable[str] | None = None, fmi: int = 2,
                  native: bool = False) -> bool:
    """Whether every FMU whose script exists is built in ``out`` from its current inputs.

    Parameters
    ----------
    out : str or pathlib.Path, optional
        Output folder (default: ``default_out(fmi)``).
    names : iterable of str, optional
        FMU names (case-insensitive); None: every FMU whose script exists.
    fmi : int, optional
        FMI major version, 2 (default) or 3.
    native : bool, optional
        The native FMUs.

    Returns
    -------
    bool
        True when :func:`ensure_built` would build nothing.

    Raises
    ------
    BuildError
        Unknown name or unsupported FMI version.
    """
    check_fmi(fmi)
    out = Path(out) if out is not None else default_folder(fmi, native)
    manifest = _read_manifest(out)
    compiler = _compiler_tag(native)
    return all(_is_current(manifest, out, name, _inputs_hash(name, locations.FMU_NAMES[name], fmi, compiler))
               for name in select(names, require_sources=False)[0])


def default_folder(fmi: int = 2, native: bool = False) -> Path:
    """The default output folder of the FMUs of FMI version ``fmi``, pythonfmu or native.

    Parameters
    ----------
    fmi : int, optional
        2 (default) or 3.
    native : bool, optional
        The native FMUs' folder (``build/fmus-native``, ``build/fmus3-native``).

    Returns
    -------
    pathlib.Path
        The folder.
    """
    check_fmi(fmi)
    if native:
        return locations.DEFAULT_OUT3_NATIVE if fmi == 3 else locations.DEFAULT_OUT_NATIVE
    return FLAVOURS[fmi].default_out


def available() -> dict[str, bool]:
    """Which FMU scripts exist.

    Returns
    -------
    dict of str to bool
        ``{name: whether its script exists}`` for every name of ``FMU_NAMES``.
    """
    return {name: script.is_file() for name, script in locations.FMU_NAMES.items()}


def select(names: Iterable[str] | None, require_sources: bool) -> tuple[list[str], list[str]]:
    """Split requested FMU names into those whose script exists and those whose does not.

    Parameters
    ----------
    names : iterable of str or None
        FMU names (case-insensitive); None: every name of ``FMU_NAMES``.
    require_sources : bool
        Whether a missing script is an error.

    Returns
    -------
    tuple of (list of str, list of str)
        (script present, script missing), in the order of ``FMU_NAMES``.

    Raises
    ------
    BuildError
        For an unknown name, or a missing script when ``require_sources``.
    """
    registry = locations.FMU_NAMES
    if names is None:
        wanted = list(registry)
    else:
        by_lower = {name.lower(): name for name in registry}
        wanted, unknown = [], []
        for name in names:
            (wanted if name.lower() in by_lower else unknown).append(by_lower.get(name.lower(), name))
        if unknown:
            raise BuildError(f"unknown FMU name(s): {', '.join(unknown)}; known names: {', '.join(registry)}")
    present = [name for name in registry if name in wanted and registry[name].is_file()]
    missing = [name for name in registry if name in wanted and name not in present]
    if require_sources and missing:
        raise BuildError("; ".join(f"{name}: its script {show(registry[name])} does not exist yet"
                                   for name in missing))
    return present, missing


def _build_many(names: Iterable[str] | None, out: str | Path | None, fmi: int, reuse: bool,
                native: bool = False) -> dict[str, Path]:
    check_fmi(fmi)
    out = Path(out) if out is not None else default_folder(fmi, native)
    present, _ = select(names, require_sources=names is not None)
    compiler = native_build.find_compiler() if native else None
    tag = _compiler_tag(native, compiler)
    built: dict[str, Path] = {}
    with build_lock(out):           # check-then-build, once, however many processes start it
        manifest = _read_manifest(out)
        for name in present:
            script = locations.FMU_NAMES[name]
            inputs = _inputs_hash(name, script, fmi, tag)
            if reuse and _is_current(manifest, out, name, inputs):
                built[name] = out / manifest[name]["file"]
                continue
            if native:
                path = native_build.build_native_fmu(script, out, model_name=name, fmi=fmi, compiler=compiler)
            else:
                path = build_fmu(script, out, model_name=name, fmi=fmi)
            manifest[name] = {
                "file": path.name,
                "script": show(script),
                "inputs_sha256": inputs,
                "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
            }
            built[name] = path
        _write_manifest(out, manifest, fmi, native)
    return built


def _builder_sources() -> list[tuple[str, bytes]]:
    """The builder's own modules and the shared unit table: a change to them rebuilds."""
    folder = Path(__file__).parent
    files = sorted(folder.rglob("*.py")) + [Path(fmi_metadata.__file__)]
    return [(path.relative_to(folder).as_posix() if path.is_relative_to(folder) else path.name, path.read_bytes())
            for path in files]


def _compiler_tag(native: bool, compiler: list[str] | None = None) -> str | None:
    """None for pythonfmu FMUs; for native ones the compiler's version ("none" without one)."""
    if not native:
        return None
    try:
        compiler = compiler or native_build.find_compiler()
    except BuildError:
        return "none"
    return native_build.compiler_version(compiler)


def _inputs_hash(name: str, script: Path, fmi: int, compiler: str | None = None) -> str:
    flavour = FLAVOURS[fmi]
    digest = hashlib.sha256()
    for part in (name, str(fmi), project_version(), package_version(flavour.package)):
        digest.update(part.encode() + b"\0")
    digest.update(sources_hash(_builder_sources()).encode())
    if compiler is not None:
        digest.update(b"native\0" + compiler.encode() + b"\0")
        native_files = sorted(path for path in native_build.NATIVE_DIR.glob("*") if path.is_file())
        digest.update(sources_hash([(path.name, path.read_bytes()) for path in native_files]).encode())
    sources = collect_sources(script, flavour.support, QUADMODEL_DIR, flavour.support_module)
    digest.update(sources_hash(sources).encode())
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


def _write_manifest(out: Path, fmus: dict, fmi: int = 2, native: bool = False) -> None:
    manifest = {"generator": "build_fmus.py (quadrotor-fmi)", "fmi": fmi, "fmus": fmus}
    if native:
        manifest["native"] = True
    write_atomically(out / MANIFEST_NAME, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())
    write_atomically(out / README_NAME, (_readme_native(fmus, fmi) if native else _readme(fmus, fmi)).encode())


def _readme_native(fmus: dict, fmi: int) -> str:
    lines = [
        "This folder holds the native FMUs of quadrotor-fmi, built by build_fmus.py --native from the block",
        f"scripts in fmus/ and the C layer in fmus/native/. It is generated: do not edit; "
        f"`python build_fmus.py --native --fmi {fmi}` rebuilds it.",
        "",
        f"Each <Name>.fmu is an FMI {fmi}.0 co-simulation FMU with a binary compiled here (no Python needed",
        "at run time) and its C sources in sources/ (buildDescription.xml), for any FMI host",
        "(docs/non-python-hosts.md).",
        "",
        f"{MANIFEST_NAME}: for each FMU its script, the hash of its build inputs and of the file.",
        f"{LOCK_NAME}: lock file that keeps concurrent builds from interleaving.",
        "",
        "FMUs:",
    ]
    lines += [f"  {entry['file']:<18} from {entry['script']}" for _, entry in sorted(fmus.items())]
    return "\n".join(lines) + "\n"


def _readme(fmus: dict, fmi: int = 2) -> str:
    flavour = FLAVOURS[fmi]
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

