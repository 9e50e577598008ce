"""Packaging one FMU: stage its sources, instantiate the block, complete its XML, zip it.

The packaging is done here rather than by ``pythonfmu build``, so that the FMU ships its
sources under names unique to it (:mod:`orchestrator.fmubuild.sources`), carries a complete
modelDescription.xml (:mod:`orchestrator.fmubuild.description`) and has reproducible bytes
(:mod:`orchestrator.fmubuild.archive`).

The layout follows pythonfmu's own builder: ``binaries/<platform>/<modelIdentifier>``
(pythonfmu's linux64 and win64 wrappers), ``resources/pythonfmu/`` (pythonfmu's Python
files), ``resources/slavemodule.txt`` (the script's module name), and the shipped sources.

FMI 3.0: the same scripts, unchanged. ``fmus/fmu_support3.py`` (the FMI 3.0 twin of
``fmu_support.py``, on pythonfmu3) is shipped as ``<prefix>fmu_support3`` and the scripts'
``from fmu_support import`` is rewritten to it. pythonfmu3's wrapper finds the model class by
a ``class X(... Fmi3Slave ...):`` line in the module named by ``slavemodule.txt``, which a
block script does not have (its class derives from QuadFmuSlave); so a generated entry
module ``<prefix>fmi3_entry.py`` defines ``class <Name>(<the script's class>, Fmi3Slave)``
and slavemodule.txt names it. The layout is pythonfmu3's: ``binaries/x86_64-linux``,
``binaries/x86_64-windows``, ``resources/pythonfmu3/``.
"""
from __future__ import annotations

import contextlib
import importlib
import importlib.abc
import importlib.machinery
import inspect
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from ..core.errors import BuildError
from .archive import content_guid, write_atomically, zip_bytes
from .description import model_description, model_description3, xml_bytes
from .locations import QUADMODEL_DIR, show
from .sources import collect_sources, model_class_name, rewrite_imports, sources_hash
from .toolchain import FLAVOURS, Flavour, check_fmi, installed_package_dir, require_package

__all__ = ["build_fmu", "module_prefix", "python_model_description", "block_instance"]


def module_prefix(model_name: str, sources: list[tuple[str, bytes]]) -> str:
    """The prefix of the module names an FMU ships its sources under.

    Parameters
    ----------
    model_name : str
        The FMU's model name.
    sources : list of (str, bytes)
        Its sources, as :func:`orchestrator.fmubuild.sources.collect_sources` returns them.

    Returns
    -------
    str
        ``qfmi_<model_name>_<first 8 hex digits of the sources' hash>_``.
    """
    return f"qfmi_{model_name}_{sources_hash(sources)[:8]}_"


def build_fmu(script: str | Path, out: str | Path, *, model_name: str | None = None,
              quadmodel: str | Path | None = QUADMODEL_DIR, support: str | Path | None = None,
              fmi: int = 2) -> Path:
    """Package one FMU script into ``out/<model_name>.fmu``.

    Parameters
    ----------
    script : str or pathlib.Path
        The FMU script; it defines one class derived from ``fmu_support.QuadFmuSlave`` and
        imports only ``from quadmodel ...`` / ``from fmu_support ...``.
    out : str or pathlib.Path
        Output folder, created if needed.
    model_name : str, optional
        The model class name (= modelIdentifier and file name); by default the class of the
        script that derives from QuadFmuSlave.
    quadmodel : str or pathlib.Path or None, optional
        The ``quadmodel`` package folder to ship (None ships none).
    support : str or pathlib.Path, optional
        The support module to ship (default ``fmus/fmu_support.py`` for FMI 2,
        ``fmus/fmu_support3.py`` for FMI 3).
    fmi : int, optional
        FMI major version: 2 (pythonfmu, default) or 3 (pythonfmu3).

    Returns
    -------
    pathlib.Path
        The written FMU.

    Raises
    ------
    BuildError
        Unsupported FMI version, missing or wrong pythonfmu(3), or a script that cannot be
        packaged (the message says which and why).
    OSError
        If a source cannot be read or the FMU cannot be written.
    """
    flavour, package_dir, resources, instance, model_name = _staged_instance(script, model_name, quadmodel,
                                                                             support, fmi)
    script = Path(script).resolve()
    out = Path(out)
    entries = {f"resources/{name}": data for name, data in resources.items()}
    binaries = [path for path in sorted((package_dir / "resources" / "binaries").rglob("*"))
                if path.suffix in (".so", ".dll", ".dylib")]
    if not binaries:
        raise BuildError(f"{flavour.package} at {package_dir} has no binaries under resources/binaries: "
                         "reinstall it (pip install --force-reinstall -e .)")
    for path in binaries:
        entries[f"binaries/{path.parent.name}/{model_name}{path.suffix}"] = path.read_bytes()
    root = _description(instance, model_name, script, fmi)
    token = "instantiationToken" if fmi == 3 else "guid"
    entries["modelDescription.xml"] = xml_bytes(root)
    root.set(token, content_guid(entries))
    entries["modelDescription.xml"] = xml_bytes(root)

    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{model_name}.fmu"
    write_atomically(target, zip_bytes(entries))
    return target


def python_model_description(script: str | Path, *, model_name: str | None = None,
                             quadmodel: str | Path | None = QUADMODEL_DIR, support: str | Path | None = None,
                             fmi: int = 2):
    """The modelDescription.xml root the pythonfmu build of ``script`` writes (GUID still empty).

    The same code path as :func:`build_fmu` (staged sources, a fresh instance of the block,
    :func:`orchestrator.fmubuild.description.model_description` / ``model_description3``), so
    that the native build (:mod:`orchestrator.fmubuild.native`) declares the same interface.

    Parameters
    ----------
    script : str or pathlib.Path
        The block script.
    model_name : str, optional
        The model class name (default: the script's QuadFmuSlave class).
    quadmodel : str or pathlib.Path or None, optional
        The ``quadmodel`` package folder the script imports.
    support : str or pathlib.Path, optional
        The support module (default: the flavour's).
    fmi : int, optional
        FMI major version, 2 or 3.

    Returns
    -------
    xml.etree.ElementTree.Element
        The ``fmiModelDescription`` root.

    Raises
    ------
    BuildError
        As :func:`build_fmu`.
    """
    _, _, _, instance, model_name = _staged_instance(script, model_name, quadmodel, support, fmi)
    return _description(instance, model_name, Path(script).resolve(), fmi)


def _description(instance, model_name: str, script: Path, fmi: int):
    return model_description3(instance, model_name, script) if fmi == 3 else \
        model_description(instance, model_name, script)


def _staged_instance(script, model_name, quadmodel, support, fmi):
    """(flavour, pythonfmu package folder, resources, fresh instance, model name) of a script."""
    check_fmi(fmi)
    flavour = FLAVOURS[fmi]
    package = require_package(flavour)
    script = Path(script).resolve()
    model_name = model_name or model_class_name(script)
    support = Path(support) if support is not None else flavour.support
    sources = collect_sources(script, support, Path(quadmodel) if quadmodel is not None else None,
                              flavour.support_module)
    prefix = module_prefix(model_name, sources)
    renames = {"fmu_support": flavour.support_module}
    resources = {prefix + arcname: rewrite_imports(data, arcname, prefix, renames) if arcname.endswith(".py")
                 else data for arcname, data in sources}
    script_module = prefix + script.stem
    if fmi == 3:
        entry_module = prefix + "fmi3_entry"
        resources[entry_module + ".py"] = _fmi3_entry(script_module, model_class_name(script), model_name)
        script_module = entry_module
    resources["slavemodule.txt"] = script_module.encode()
    package_dir = installed_package_dir(package)
    for path in sorted(package_dir.glob("*.py")):
        resources[f"{flavour.package}/{path.name}"] = path.read_bytes()

    instance = _instantiate(resources, prefix, script_module, model_name, script, flavour)
    return flavour, package_dir, resources, instance, model_name


def block_instance(script: str | Path, model_name: str | None = None, fmi: int = 2):
    """A fresh instance of a block script's model class, staged and imported as :func:`build_fmu` does.

    Its ``vars`` are the declared variables by value reference and its attributes their start
    values; the native C code generator (:mod:`orchestrator.fmubuild.native_codegen`) reads
    the block's declaration from it.

    Parameters
    ----------
    script : str or pathlib.Path
        The FMU script.
    model_name : str, optional
        The model class name (default: the script's class derived from QuadFmuSlave).
    fmi : int, optional
        FMI major version of the support module used (default 2).

    Returns
    -------
    QuadFmuSlave
        The instance (instance name ``"build"``).

    Raises
    ------
    BuildError
        As :func:`build_fmu`.
    """
    return _staged_instance(script, model_name, QUADMODEL_DIR, None, fmi)[3]


class _StagingFinder(importlib.abc.MetaPathFinder):
    """Finds the top-level modules named ``<prefix>*`` in the staging folder, and nothing else.

    The staged sources import each other by absolute name (``from <prefix>fmu_support
    import``); this finder resolves exactly those names, so the builder never puts the
    staging folder on ``sys.path`` (where it would shadow any other module for the time of
    the import).
    """

    def __init__(self, prefix: str, folder: str):
        self.prefix, self.folder = prefix, folder

    def find_spec(self, fullname, path=None, target=None):
        """The spec of a staged top-level module.

        Parameters
        ----------
        fullname : str
            The module's full name.
        path : list of str, optional
            The parent package's ``__path__``; None for a top-level module.
        target : module, optional
            Unused (a reload target).

        Returns
        -------
        importlib.machinery.ModuleSpec or None
            The staged module's spec for a top-level ``<prefix>*`` name, else None (the
            other finders decide).
        """
        if path is None and fullname.startswith(self.prefix):
            return importlib.machinery.PathFinder.find_spec(fullname, [self.folder])
        return None


@contextlib.contextmanager
def _staged_modules(prefix: str, folder: str) -> Iterator[None]:
    """Make the staged ``<prefix>*`` modules importable, and forget them again afterwards."""
    finder = _StagingFinder(prefix, folder)
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)
        for name in [name for name in sys.modules if name.startswith(prefix)]:
            del sys.modules[name]


def _instantiate(resources: dict[str, bytes], prefix: str, module_name: str, model_name: str, script: Path,
                 flavour: Flavour):
    """Import the staged script under its shipped name and instantiate the model class.

    Like pythonfmu's builder (the XML start values are the attribute values of a fresh
    instance), but from a staging copy, and every staged module is removed from
    ``sys.modules`` again, so a later in-process load of the FMU imports its own copy.
    """
    with tempfile.TemporaryDirectory(prefix="qfmi_build_") as staging:
        staging_dir = Path(staging)
        for name, data in resources.items():
            if name.startswith(flavour.package + "/"):
                continue  # the building interpreter's own pythonfmu(3) is used
            path = staging_dir / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        with _staged_modules(prefix, staging):
            try:
                module = importlib.import_module(module_name)
                cls = _model_class(module, model_name, script) if flavour.fmi == 2 else \
                    _model_class3(module, model_name, script)
                return cls(instance_name="build", resources=staging)
            except BuildError:
                raise
            except Exception as error:
                raise BuildError(f"{show(script)}: importing or instantiating {model_name} failed: "
                                 f"{type(error).__name__}: {error}") from error


def _model_class(module, model_name: str, script: Path) -> type:
    """Find the class pythonfmu's wrapper will instantiate, and check it is ``model_name``.

    The wrapper takes, among the classes in the script's namespace, the one with Fmi2Slave
    deepest in its method resolution order.
    """
    from pythonfmu import Fmi2Slave

    depth = {obj: inspect.getmro(obj).index(Fmi2Slave) for _, obj in inspect.getmembers(module, inspect.isclass)
             if issubclass(obj, Fmi2Slave) and obj is not Fmi2Slave}
    if not depth:
        raise BuildError(f"{show(script)}: no class derived from QuadFmuSlave")
    deepest = max(depth.values())
    candidates = [cls for cls, d in depth.items() if d == deepest]
    if len(candidates) != 1:
        raise BuildError(f"{show(script)}: ambiguous model class, {sorted(c.__name__ for c in candidates)} "
                         "are equally derived from Fmi2Slave")
    cls = candidates[0]
    if cls.__name__ != model_name:
        raise BuildError(f"{show(script)}: defines model class {cls.__name__}, expected {model_name}")
    return _checked(cls, model_name, script, support_module="fmu_support")


def _model_class3(module, model_name: str, script: Path) -> type:
    """The FMI 3.0 entry class (see the module docstring), checked like :func:`_model_class`."""
    from pythonfmu3 import Fmi3Slave

    cls = getattr(module, model_name, None)
    if not (inspect.isclass(cls) and issubclass(cls, Fmi3Slave)):
        raise BuildError(f"{show(script)}: the FMI 3 entry module defines no class {model_name} derived from "
                         "Fmi3Slave")
    return _checked(cls, model_name, script, support_module="fmu_support3")


def _checked(cls: type, model_name: str, script: Path, support_module: str) -> type:
    """``cls`` if it is concrete, derives from the support module's QuadFmuSlave and
    implements compute_outputs() where it declares direct feedthrough."""
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(cls.__abstractmethods__))
        raise BuildError(f"{show(script)}: {model_name} does not implement {missing}")
    support = next((base for base in inspect.getmro(cls) if base.__name__ == "QuadFmuSlave"), None)
    if support is None or (support_module == "fmu_support3" and not support.__module__.endswith(support_module)):
        raise BuildError(f"{show(script)}: {model_name} must derive from fmu_support.QuadFmuSlave")
    if cls.DIRECT_FEEDTHROUGH and cls.compute_outputs is support.compute_outputs:
        raise BuildError(f"{show(script)}: {model_name} declares DIRECT_FEEDTHROUGH but does not "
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
            f'    """{model_name} as an FMI 3.0 co-simulation FMU (the class of the block script).'
            '"""\n').encode()
