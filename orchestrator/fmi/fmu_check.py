"""Checks of an FMU archive before its shared library is loaded, so a broken FMU is a message.

``archive_problems`` looks inside the zip (without extracting it) for what loading needs:

- it is a zip archive with a modelDescription.xml whose GUID (FMI 2.0 ``guid``, FMI 3.0
  ``instantiationToken``) is the one the system was validated with (an FMU replaced after
  validation, or whose XML was edited, is refused);
- a binary for this platform, ``binaries/<platform>/<modelIdentifier><ext>``, that starts like
  a shared library of this system (ELF on Linux, Mach-O on macOS, PE on Windows); a garbage
  file there would fail in ``dlopen`` or worse;
- for FMUs made with pythonfmu / pythonfmu3 (``resources/slavemodule.txt``): the resources
  folder names its module and that module's ``.py`` file is there. Without it pythonfmu's
  binary dereferences a null Python object and the host segfaults.

``kept_working_directory`` restores the working directory around a library load: fmpy changes
into the binaries folder and does not change back when loading fails, and the master then
removes that folder, leaving the process in a deleted directory (relative output paths fail).
"""
from __future__ import annotations

import contextlib
import os
import re
import sys
import zipfile
from pathlib import Path
from typing import Iterator

_MAGIC = {"linux": (b"\x7fELF",), "darwin": (b"\xcf\xfa\xed\xfe", b"\xce\xfa\xed\xfe", b"\xca\xfe\xba\xbe"),
          "win32": (b"MZ",)}
_GUID_RE = {"2": re.compile(rb'\bguid\s*=\s*"([^"]*)"'), "3": re.compile(rb'\binstantiationToken\s*=\s*"([^"]*)"')}


def _platform_folder(fmi_version: str) -> str:
    import fmpy

    return fmpy.platform_tuple if fmi_version.startswith("3.") else fmpy.platform


def archive_problems(fmu: str | os.PathLike, model_description) -> list[str]:
    """What would stop ``fmu`` from loading, as messages; the archive is read, not extracted.

    Parameters
    ----------
    fmu : str or os.PathLike
        The FMU archive.
    model_description : fmpy.model_description.ModelDescription
        The model description the system was validated with: its GUID (FMI 3.0 instantiation
        token), ``fmiVersion`` and Co-Simulation ``modelIdentifier`` are expected in the archive.

    Returns
    -------
    list of str
        One message per problem (not a zip, no modelDescription.xml, another GUID, no binary for
        this platform or not a shared library of it, a pythonfmu FMU without its module); empty
        when none is found.
    """
    import fmpy

    path = Path(fmu)
    try:
        archive = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        return [f"'{path.name}' is not a readable FMU (zip archive): {exc}"]
    problems = []
    with archive:
        names = set(archive.namelist())
        if "modelDescription.xml" not in names:
            return [f"'{path.name}' has no modelDescription.xml"]
        version = model_description.fmiVersion
        xml = archive.read("modelDescription.xml")
        match = _GUID_RE["3" if version.startswith("3.") else "2"].search(xml)
        found = match.group(1).decode("utf-8", "replace") if match else None
        if found != model_description.guid:
            problems.append(f"'{path.name}': the GUID in its modelDescription.xml ({found}) is not the one "
                            f"the system was validated with ({model_description.guid}); the FMU changed")
        identifier = model_description.coSimulation.modelIdentifier
        folder = _platform_folder(version)
        binary = f"binaries/{folder}/{identifier}{fmpy.sharedLibraryExtension}"
        if binary not in names:
            present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
            problems.append(f"'{path.name}' has no binary for this platform ({binary}; it has "
                            f"{', '.join(present) or 'no binaries'})")
        else:
            magic = _MAGIC.get(sys.platform if sys.platform in _MAGIC else "linux")
            with archive.open(binary) as f:
                head = f.read(4)
            if magic and not head.startswith(magic):
                problems.append(f"'{path.name}': {binary} is not a shared library of this platform")
        if "resources/slavemodule.txt" in names:
            module = archive.read("resources/slavemodule.txt").decode("utf-8", "replace").strip()
            if not module or f"resources/{module}.py" not in names:
                problems.append(f"'{path.name}': pythonfmu FMU without its Python module (resources/"
                                f"slavemodule.txt names '{module}', resources/{module}.py is missing)")
        elif "pythonfmu" in (getattr(model_description, "generationTool", "") or "").lower():
            problems.append(f"'{path.name}': pythonfmu FMU without its resources (resources/slavemodule.txt "
                            f"is missing)")
    return problems


@contextlib.contextmanager
def kept_working_directory() -> Iterator[None]:
    """Restore the working directory after the block, whatever happens in it.

    Yields
    ------
    None
    """
    cwd = os.getcwd()
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.chdir(cwd)


class BrokenFmu(Exception):
    """An FMU archive that cannot be loaded (``archive_problems``)."""


def check_before_load(fmu: str | os.PathLike, model_description) -> None:
    """Refuse an FMU that ``archive_problems`` finds broken.

    Parameters
    ----------
    fmu : str or os.PathLike
        The FMU archive.
    model_description : fmpy.model_description.ModelDescription
        The model description the system was validated with.

    Raises
    ------
    BrokenFmu
        With every problem found, ``"; "``-joined.
    """
    problems = archive_problems(fmu, model_description)
    if problems:
        raise BrokenFmu("; ".join(problems))
