"""The FMU-export packages the FMUs are made with: pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0)."""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from types import ModuleType

from ..core.errors import BuildError
from .locations import DEFAULT_OUT, DEFAULT_OUT3, SUPPORT_FILE, SUPPORT_FILE3

__all__ = ["SUPPORTED_FMI_VERSIONS", "PYTHONFMU_SERIES", "PYTHONFMU3_SERIES", "Flavour", "FLAVOURS",
           "check_fmi", "default_out", "require_package", "installed_package_dir", "package_version"]

SUPPORTED_FMI_VERSIONS = (2, 3)
PYTHONFMU_SERIES = "0.7."
PYTHONFMU3_SERIES = "0.3."


@dataclass(frozen=True)
class Flavour:
    """What differs between the FMI 2.0 and the FMI 3.0 builds.

    Parameters
    ----------
    fmi : int
        FMI major version, 2 or 3.
    package : str
        The FMU-export package shipped in ``resources/`` (``pythonfmu`` or ``pythonfmu3``).
    series : str
        The version prefix of that package the FMUs support (``"0.7."``).
    support : pathlib.Path
        The support module of ``fmus/`` the block classes derive from.
    support_module : str
        The name it is shipped under, before the FMU's prefix.
    default_out : pathlib.Path
        The default output folder.
    """

    fmi: int
    package: str
    series: str
    support: Path
    support_module: str
    default_out: Path


#: FMI major version -> its flavour.
FLAVOURS = {
    2: Flavour(2, "pythonfmu", PYTHONFMU_SERIES, SUPPORT_FILE, "fmu_support", DEFAULT_OUT),
    3: Flavour(3, "pythonfmu3", PYTHONFMU3_SERIES, SUPPORT_FILE3, "fmu_support3", DEFAULT_OUT3),
}


def check_fmi(fmi: int) -> None:
    """Check that FMUs of FMI major version ``fmi`` can be built.

    Parameters
    ----------
    fmi : int
        The requested FMI major version.

    Raises
    ------
    BuildError
        If ``fmi`` is neither 2 nor 3.
    """
    if fmi not in SUPPORTED_FMI_VERSIONS:
        raise BuildError(f"FMI {fmi} is not supported: FMI 2.0 (--fmi 2, pythonfmu) and FMI 3.0 "
                         "(--fmi 3, pythonfmu3) co-simulation FMUs are built")


def default_out(fmi: int = 2) -> Path:
    """The default output folder of FMI version ``fmi``.

    Parameters
    ----------
    fmi : int, optional
        FMI major version, 2 (default) or 3.

    Returns
    -------
    pathlib.Path
        ``build/fmus`` (2) or ``build/fmus3`` (3) of the source checkout; installed, the
        same names in the user cache folder (see :mod:`orchestrator.fmubuild.locations`).

    Raises
    ------
    BuildError
        If ``fmi`` is not supported.
    """
    check_fmi(fmi)
    return FLAVOURS[fmi].default_out


def require_package(flavour: Flavour) -> ModuleType:
    """The FMU-export package of ``flavour``, imported and checked.

    Parameters
    ----------
    flavour : Flavour
        The FMI 2.0 or FMI 3.0 flavour.

    Returns
    -------
    module
        ``pythonfmu`` or ``pythonfmu3``.

    Raises
    ------
    BuildError
        If the package is not installed or not of the supported version series.
    """
    name, series = flavour.package, flavour.series
    what = "the FMUs" if flavour.fmi == 2 else "the FMI 3.0 FMUs"
    support = flavour.support_module
    try:
        package = importlib.import_module(name)
    except ImportError:
        raise BuildError(f"{name} is not installed; {what} are built with it: "
                         f"pip install '{name}=={series}*' (or pip install -e . in the repository)") from None
    if not package.__version__.startswith(series):
        raise BuildError(f"{name} {package.__version__} is installed, but {what} need {name} "
                         f"{series}x (its wrapper's status handling is what {support} relies on)")
    return package


def installed_package_dir(package: ModuleType) -> Path:
    """The installed folder of pythonfmu / pythonfmu3, with its binaries.

    Not ``package.__file__``: in a process that has run one of these FMUs, the imported module
    may be the copy an FMU ships in its resources/ (pythonfmu puts that folder first on
    sys.path), which has no binaries; an FMU built from it would not load.

    Parameters
    ----------
    package : module
        The imported ``pythonfmu`` or ``pythonfmu3``.

    Returns
    -------
    pathlib.Path
        The folder of the installed distribution, else that of ``package``.
    """
    try:
        folder = Path(metadata.distribution(package.__name__).locate_file(package.__name__))
        if (folder / "__init__.py").exists():
            return folder
    except metadata.PackageNotFoundError:
        pass
    return Path(package.__file__).parent


def package_version(package: str) -> str:
    """The installed version of a distribution.

    Parameters
    ----------
    package : str
        Distribution name, e.g. ``"pythonfmu"``.

    Returns
    -------
    str
        Its version, or ``"missing"`` when it is not installed.
    """
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "missing"
