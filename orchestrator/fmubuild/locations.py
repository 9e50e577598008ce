"""Where the builder finds the FMU sources and where it puts the FMUs.

The FMU sources are the files of the repository's ``fmus/`` folder: the block scripts, the
support modules ``fmu_support.py`` / ``fmu_support3.py`` / ``fmu_block.py`` and the
``quadmodel`` package. They are found, in this order:

1. In a source checkout (this package at ``<checkout>/orchestrator/fmubuild/`` next to
   ``<checkout>/fmus/``, ``pyproject.toml`` and ``build_fmus.py``): ``<checkout>/fmus``.
   This covers ``python3 build_fmus.py`` without an install and editable installs.
2. Installed (a non-editable ``pip install``): the package data
   ``orchestrator.fmubuild.fmus`` (the wheel maps the repository's ``fmus/*.py`` there,
   see ``pyproject.toml``) and the installed ``quadmodel`` package.

The FMUs go to ``<checkout>/build/fmus`` (FMI 2.0) and ``<checkout>/build/fmus3`` (FMI 3.0)
in a source checkout; installed, to the user cache folder
``$XDG_CACHE_HOME/quadrotor-fmi/fmus`` and ``.../fmus3`` (``~/.cache/quadrotor-fmi/...``
when ``XDG_CACHE_HOME`` is unset or not an absolute path).
"""
from __future__ import annotations

import importlib.util
import os
import tomllib
from importlib import metadata
from pathlib import Path

__all__ = ["FMUS_DIR", "QUADMODEL_DIR", "CHECKOUT_ROOT", "SUPPORT_FILE", "SUPPORT_FILE3", "BLOCK_FILE",
           "BLOCK_MODULE", "DEFAULT_OUT", "DEFAULT_OUT3", "DEFAULT_OUT_NATIVE", "DEFAULT_OUT3_NATIVE", "FMU_NAMES", "DISTRIBUTION", "user_cache_dir",
           "project_version", "show"]

#: The distribution name of the project (its ``pyproject.toml`` name).
DISTRIBUTION = "quadrotor-fmi"
#: The FMU source files every FMU needs; their presence identifies a folder of FMU sources.
_MARKER = "fmu_block.py"


def _checkout_root() -> Path | None:
    """The source checkout this package is part of, or None when it is installed."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "build_fmus.py").is_file() \
            and (root / "fmus" / _MARKER).is_file():
        return root
    return None


def _installed_dir(package: str) -> Path | None:
    """The folder of an importable package, found without importing it (None if absent)."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        return None
    locations = list(spec.submodule_search_locations or ()) if spec is not None else []
    return Path(locations[0]) if locations else None


def _sources_dir() -> Path:
    if CHECKOUT_ROOT is not None:
        return CHECKOUT_ROOT / "fmus"
    installed = _installed_dir(__package__ + ".fmus")
    if installed is not None and (installed / _MARKER).is_file():
        return installed
    # Not found: keep a path that names what is missing; available() then reports every
    # script as missing and build() says which file does not exist.
    return Path(__file__).resolve().parent / "fmus"


def _quadmodel_dir() -> Path:
    if (FMUS_DIR / "quadmodel").is_dir():
        return FMUS_DIR / "quadmodel"
    installed = _installed_dir("quadmodel")
    return installed if installed is not None else FMUS_DIR / "quadmodel"


def user_cache_dir() -> Path:
    """The project's folder in the user cache (XDG base directory specification).

    Returns
    -------
    pathlib.Path
        ``$XDG_CACHE_HOME/quadrotor-fmi``, or ``~/.cache/quadrotor-fmi`` when
        ``XDG_CACHE_HOME`` is unset, empty or relative (the specification says to ignore a
        relative value).
    """
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and Path(base).is_absolute() else Path.home() / ".cache"
    return root / DISTRIBUTION


#: The source checkout, or None when the package is installed.
CHECKOUT_ROOT = _checkout_root()
#: The folder of the FMU scripts and the support modules.
FMUS_DIR = _sources_dir()
#: The ``quadmodel`` package shipped in every FMU.
QUADMODEL_DIR = _quadmodel_dir()
SUPPORT_FILE = FMUS_DIR / "fmu_support.py"
SUPPORT_FILE3 = FMUS_DIR / "fmu_support3.py"
#: The FMI-version-independent core both support modules import (``from fmu_block import``).
BLOCK_FILE = FMUS_DIR / _MARKER
BLOCK_MODULE = "fmu_block"
_OUT_ROOT = CHECKOUT_ROOT / "build" if CHECKOUT_ROOT is not None else user_cache_dir()
DEFAULT_OUT = _OUT_ROOT / "fmus"
DEFAULT_OUT3 = _OUT_ROOT / "fmus3"
#: The native FMUs (C, no Python at run time: orchestrator.fmubuild.native) have folders of their own.
DEFAULT_OUT_NATIVE = _OUT_ROOT / "fmus-native"
DEFAULT_OUT3_NATIVE = _OUT_ROOT / "fmus3-native"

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


def project_version() -> str:
    """The project's version, as the FMUs' ``generationTool`` names it.

    Returns
    -------
    str
        ``project.version`` of the checkout's ``pyproject.toml`` in a source checkout, else
        the installed distribution's version, else ``"0+unknown"``.
    """
    if CHECKOUT_ROOT is not None:
        try:
            with open(CHECKOUT_ROOT / "pyproject.toml", "rb") as stream:
                return str(tomllib.load(stream)["project"]["version"])
        except (OSError, KeyError, tomllib.TOMLDecodeError):
            pass
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "0+unknown"


def show(path: str | Path) -> str:
    """A path as messages show it.

    Parameters
    ----------
    path : str or pathlib.Path
        Any path.

    Returns
    -------
    str
        Relative to the checkout in a source checkout (``fmus/quadrotor.py``); installed, a
        path in the FMU sources as ``fmus/<name>``; any other path as given.
    """
    resolved = Path(path).resolve()
    if CHECKOUT_ROOT is not None:
        try:
            return resolved.relative_to(CHECKOUT_ROOT).as_posix()
        except ValueError:
            return str(path)
    try:
        return "fmus/" + resolved.relative_to(FMUS_DIR.resolve()).as_posix()
    except ValueError:
        return str(path)
