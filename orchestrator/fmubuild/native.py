"""Packaging one native FMU: the block's C code and the FMI layer, compiled, with its sources.

A native FMU runs without Python: its ``binaries/<platform>/<modelIdentifier>.so`` is the
block's C code (generated from the Python block by :mod:`orchestrator.fmubuild.native_codegen`)
compiled together with the hand-written, block-independent FMI layer of ``fmus/native/``
(``qfmi_core.c`` + ``fmi2_layer.c`` or ``fmi3_layer.c``) by the system C compiler.

- ``sources/`` holds every C file and header it was compiled from and
  ``sources/buildDescription.xml`` (the FMI 3.0 build description, which FMI 2.0.4 adopts;
  the FMI 2.0 modelDescription.xml also lists the C files in ``<SourceFiles>``), so a user's
  compiler can build it for Windows or macOS.
- The modelDescription.xml is the one the pythonfmu build writes for the same block
  (:func:`orchestrator.fmubuild.package.python_model_description`, the same code path),
  changed only where the native FMU differs: ``generationTool`` and the source files.
- Reproducible bytes: the compiler runs in a staging folder on relative file names, the zip
  is :func:`orchestrator.fmubuild.archive.zip_bytes`, the GUID is content-derived.
"""
from __future__ import annotations

import os
import platform
import shlex
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

from ..core.errors import BuildError
from .archive import content_guid, write_atomically, zip_bytes
from .description import xml_bytes
from .locations import FMUS_DIR, QUADMODEL_DIR, project_version, show
from .package import python_model_description
from .toolchain import check_fmi

__all__ = ["NATIVE_DIR", "CFLAGS", "NoCompilerError", "find_compiler", "compiler_version", "layer_sources",
           "block_sources", "platform_folder", "compile_binary", "build_description", "build_native_fmu"]

#: The hand-written C of the native FMUs: the FMI layers, the interface header, the FMI headers.
NATIVE_DIR = FMUS_DIR / "native"
#: The compiler flags (-ffp-contract=off: every multiply and add rounded on its own, as in
#: Python; -fvisibility=hidden: only the fmi* functions are exported).
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fvisibility=hidden")
_COMMON = ("qfmi_block.h", "qfmi_core.h", "qfmi_core.c")
_LAYERS = {
    2: ("fmi2_layer.c", "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3_layer.c", "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


class NoCompilerError(BuildError):
    """No C compiler was found (the native FMUs cannot be built here)."""


def find_compiler() -> list[str]:
    """The C compiler command: ``$CC`` if set, else the first of cc, gcc, clang on the PATH.

    Returns
    -------
    list of str
        The command and its own arguments (``$CC`` may carry some, e.g. ``"ccache gcc"``).

    Raises
    ------
    NoCompilerError
        If ``$CC`` names no program, or none of cc, gcc, clang is installed.
    """
    chosen = os.environ.get("CC", "").strip()
    if chosen:
        command = shlex.split(chosen)
        if shutil.which(command[0]) is None:
            raise NoCompilerError(f"CC={chosen!r} is not a program on the PATH")
        return command
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path is not None:
            return [path]
    raise NoCompilerError("no C compiler found (cc, gcc or clang on the PATH, or CC): the native FMUs are "
                          "compiled here; install one (Debian/Ubuntu: apt-get install gcc)")


def compiler_version(command: list[str]) -> str:
    """The first line of ``<compiler> --version`` (part of the rebuild hash).

    Parameters
    ----------
    command : list of str
        The compiler command (:func:`find_compiler`).

    Returns
    -------
    str
        E.g. ``"gcc (Debian 12.2.0-14) 12.2.0"``; ``"unknown"`` when it does not answer.
    """
    try:
        result = subprocess.run([*command, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    lines = result.stdout.strip().splitlines()
    return lines[0] if lines else "unknown"


def layer_sources(fmi: int) -> dict[str, bytes]:
    """The hand-written sources every native FMU of FMI version ``fmi`` is compiled from.

    Parameters
    ----------
    fmi : int
        2 or 3.

    Returns
    -------
    dict of str to bytes
        File name -> content: ``qfmi_block.h``, ``qfmi_core.h/.c``, the layer and its FMI headers.

    Raises
    ------
    BuildError
        If a file of ``fmus/native/`` is missing.
    """
    check_fmi(fmi)
    files = {}
    for name in _COMMON + _LAYERS[fmi]:
        path = NATIVE_DIR / name
        try:
            files[name] = path.read_bytes()
        except OSError as error:
            raise BuildError(f"{show(path)}: cannot read it ({error.strerror or error})") from None
    return files


def block_sources(name: str) -> dict[str, bytes]:
    """The generated C sources of block ``name`` (:mod:`orchestrator.fmubuild.native_codegen`).

    Parameters
    ----------
    name : str
        The block's modelIdentifier, e.g. ``"Saturation"``.

    Returns
    -------
    dict of str to bytes
        File name -> content; the block file defines ``QFMI_BLOCK``.

    Raises
    ------
    BuildError
        If the generator is not installed or has no C code for this block.
    """
    try:
        from . import native_codegen
    except ImportError as error:
        raise BuildError(f"{name}: the C code generator orchestrator.fmubuild.native_codegen cannot be imported "
                         f"({error}); pip install -e '.[native]'") from None
    try:
        return dict(native_codegen.block_sources(name))
    except KeyError:
        raise BuildError(f"{name}: no native C code for this block yet (orchestrator.fmubuild.native_codegen "
                         f"generates {', '.join(getattr(native_codegen, 'BLOCK_NAMES', ())) or 'none'})") from None


def platform_folder(fmi: int) -> tuple[str, str]:
    """The ``binaries/`` folder and the library suffix of this platform.

    Parameters
    ----------
    fmi : int
        2 (``linux64``, ``darwin64``) or 3 (``x86_64-linux``, ``aarch64-darwin`` ...).

    Returns
    -------
    tuple of (str, str)
        (folder name, ``".so"`` or ``".dylib"``).

    Raises
    ------
    BuildError
        On a platform the builder does not compile for (Windows: compile ``sources/`` there).
    """
    system, machine = platform.system(), platform.machine().lower()
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    if system == "Linux":
        return ("linux64" if machine == "x86_64" else f"{machine}-linux") if fmi == 2 else f"{machine}-linux", ".so"
    if system == "Darwin":
        return ("darwin64" if fmi == 2 else f"{machine}-darwin"), ".dylib"
    raise BuildError(f"native FMUs are compiled on Linux and macOS only, not on {system}: build them elsewhere, or "
                     "compile the sources/ of a native FMU with your own compiler (docs/non-python-hosts.md)")


def compile_binary(sources: Mapping[str, bytes], model_name: str, *, compiler: list[str] | None = None,
                   defines: Mapping[str, str] | None = None) -> bytes:
    """Compile the C files of ``sources`` into one shared library and return its bytes.

    Parameters
    ----------
    sources : mapping of str to bytes
        File name -> content of every C file and header (one flat folder).
    model_name : str
        The library's name (``<model_name>.so``), for messages too.
    compiler : list of str, optional
        The compiler command (default :func:`find_compiler`).
    defines : mapping of str to str, optional
        Preprocessor definitions (``-DNAME=VALUE``).

    Returns
    -------
    bytes
        The library.

    Raises
    ------
    NoCompilerError
        If no compiler is found.
    BuildError
        If the compiler fails (with its messages).
    """
    command = list(compiler) if compiler is not None else find_compiler()
    c_files = sorted(name for name in sources if name.endswith(".c"))
    flags = [f"-D{key}={value}" for key, value in sorted((defines or {}).items())]
    with tempfile.TemporaryDirectory(prefix="qfmi_native_") as staging:
        for name, data in sources.items():
            (Path(staging) / name).write_bytes(data)
        target = model_name + ".so"
        arguments = [*command, *CFLAGS, *flags, "-I.", "-o", target, *c_files, "-lm"]
        try:
            result = subprocess.run(arguments, cwd=staging, capture_output=True, text=True)
        except OSError as error:
            raise NoCompilerError(f"cannot run the C compiler {command[0]}: {error.strerror or error}") from None
        if result.returncode != 0:
            raise BuildError(f"{model_name}: the C compiler failed ({shlex.join(arguments)}):\n"
                             f"{result.stderr.strip()}")
        return (Path(staging) / target).read_bytes()


def build_description(model_name: str, sources: Mapping[str, bytes], defines: Mapping[str, str] | None = None) -> bytes:
    """``sources/buildDescription.xml``: one build configuration, every C file of ``sources``.

    Parameters
    ----------
    model_name : str
        The modelIdentifier.
    sources : mapping of str to bytes
        The shipped sources (their C files are listed, sorted).
    defines : mapping of str to str, optional
        Preprocessor definitions to list.

    Returns
    -------
    bytes
        The document (FMI 3.0's schema, which FMI 2.0.4 adopts for ``sources/``).
    """
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    configuration = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_name})
    file_set = ET.SubElement(configuration, "SourceFileSet", {"language": "C99"})
    for name in sorted(name for name in sources if name.endswith(".c")):
        ET.SubElement(file_set, "SourceFile", {"name": name})
    for key, value in sorted((defines or {}).items()):
        ET.SubElement(file_set, "PreprocessorDefinition", {"name": key, "value": value})
    ET.SubElement(configuration, "Library", {"name": "m", "description": "the C math library (-lm)"})
    return xml_bytes(root)


def native_description(root: ET.Element, fmi: int, sources: Mapping[str, bytes]) -> ET.Element:
    """Turn the pythonfmu build's modelDescription root into the native FMU's (in place).

    Only what differs: ``generationTool`` names the native build, and the FMI 2.0
    ``<CoSimulation>`` lists the C files in ``<SourceFiles>`` (FMI 3.0 lists them in
    ``sources/buildDescription.xml`` only). Every variable, unit, bound, dependency and
    capability flag (``canGetAndSetFMUstate``, ``canSerializeFMUstate``: true) stays as it is.

    Parameters
    ----------
    root : xml.etree.ElementTree.Element
        :func:`orchestrator.fmubuild.package.python_model_description` of the block.
    fmi : int
        2 or 3.
    sources : mapping of str to bytes
        The shipped sources.

    Returns
    -------
    xml.etree.ElementTree.Element
        ``root``.
    """
    root.set("generationTool", f"quadrotor-fmi {project_version()} (native C)")
    if fmi == 2:
        cosimulation = root.find("CoSimulation")
        files = ET.Element("SourceFiles")
        for name in sorted(name for name in sources if name.endswith(".c")):
            ET.SubElement(files, "File", {"name": name})
        cosimulation.insert(0, files)
    return root


def build_native_fmu(script: str | Path, out: str | Path, *, block: Mapping[str, bytes] | None = None,
                     model_name: str | None = None, fmi: int = 2, quadmodel: str | Path | None = QUADMODEL_DIR,
                     defines: Mapping[str, str] | None = None, compiler: list[str] | None = None) -> Path:
    """Build ``out/<model_name>.fmu``, the native FMU of a block.

    Parameters
    ----------
    script : str or pathlib.Path
        The Python block script (its interface is the FMU's modelDescription).
    out : str or pathlib.Path
        Output folder, created if needed.
    block : mapping of str to bytes, optional
        The block's C sources (default :func:`block_sources` of ``model_name``).
    model_name : str, optional
        The modelIdentifier (default: the script's model class).
    fmi : int, optional
        FMI major version, 2 (default) or 3.
    quadmodel : str or pathlib.Path or None, optional
        The ``quadmodel`` package the script imports.
    defines : mapping of str to str, optional
        Preprocessor definitions for the block's C code (listed in the build description).
    compiler : list of str, optional
        The compiler command (default :func:`find_compiler`).

    Returns
    -------
    pathlib.Path
        The written FMU.

    Raises
    ------
    NoCompilerError
        If no C compiler is found.
    BuildError
        If the script, the C code or the compiler fails (the message says which and why).
    """
    check_fmi(fmi)
    folder, suffix = platform_folder(fmi)
    command = list(compiler) if compiler is not None else find_compiler()
    root = python_model_description(script, model_name=model_name, quadmodel=quadmodel, fmi=fmi)
    model_name = root.find("CoSimulation").get("modelIdentifier")
    sources = dict(layer_sources(fmi))
    block_files = dict(block) if block is not None else block_sources(model_name)
    clash = sorted(set(block_files) & set(sources))
    if clash:
        raise BuildError(f"{model_name}: the block's C sources {clash} clash with the FMI layer's files")
    sources.update(block_files)
    binary = compile_binary(sources, model_name, compiler=command, defines=defines)
    entries = {f"sources/{name}": data for name, data in sources.items()}
    entries["sources/buildDescription.xml"] = build_description(model_name, sources, defines)
    entries[f"binaries/{folder}/{model_name}{suffix}"] = binary
    native_description(root, fmi, sources)
    token = "instantiationToken" if fmi == 3 else "guid"
    entries["modelDescription.xml"] = xml_bytes(root)
    root.set(token, content_guid(entries))
    entries["modelDescription.xml"] = xml_bytes(root)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{model_name}.fmu"
    write_atomically(target, zip_bytes(entries))
    return target
