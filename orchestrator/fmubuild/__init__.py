"""Build the project's FMUs: FMI 2.0 co-simulation (pythonfmu 0.7) or FMI 3.0 (pythonfmu3 0.3).

From Python: :func:`build` builds unconditionally, :func:`ensure_built` rebuilds only what
changed since the last build (the orchestrator calls it before a run), and
:func:`build_fmu` builds one FMU from any script (the tests use it with fixture scripts).
From the shell: ``python3 build_fmus.py --help`` (a thin entry point over :func:`main`).

One module per concern:

- :mod:`.locations`: where the FMU sources are (source checkout or installed package data)
  and where the FMUs go by default (``build/fmus`` of the checkout, else the user cache);
- :mod:`.toolchain`: pythonfmu / pythonfmu3, the FMI 2.0 and 3.0 flavours;
- :mod:`.sources`: the shipped sources, their hash, and their renamed imports;
- :mod:`.description`: the completed FMI 2.0 / 3.0 modelDescription.xml;
- :mod:`.archive`: the deterministic zip and the content-derived GUID;
- :mod:`.package`: packaging one FMU (:func:`build_fmu`);
- :mod:`.native`: packaging one native FMU (C, no Python at run time: :func:`build_native_fmu`);
- :mod:`.cache`: many FMUs, the manifest, :func:`ensure_built`;
- :mod:`.command`: the command line.

Reproducible bytes: the GUID is derived from the content, generationDateAndTime comes from
``SOURCE_DATE_EPOCH`` or the commit time of git HEAD (in a source checkout), and the zip has
sorted entries with fixed timestamps, so two builds of the same sources are byte-identical.
"""
from ..core.errors import BuildError
from .archive import ZIP_TIMESTAMP
from .cache import available, build, default_folder, ensure_built, is_up_to_date
from .command import main
from .locations import (BLOCK_FILE, DEFAULT_OUT, DEFAULT_OUT3, DEFAULT_OUT3_NATIVE, DEFAULT_OUT_NATIVE, FMU_NAMES,
                        FMUS_DIR, QUADMODEL_DIR, SUPPORT_FILE, SUPPORT_FILE3)
from .native import NoCompilerError, build_native_fmu, find_compiler
from .package import build_fmu
from .sources import SHIPPED_MODULES
from .toolchain import SUPPORTED_FMI_VERSIONS, default_out

__all__ = ["BuildError", "ZIP_TIMESTAMP", "available", "build", "default_folder", "ensure_built", "is_up_to_date",
           "main", "BLOCK_FILE", "DEFAULT_OUT", "DEFAULT_OUT3", "DEFAULT_OUT_NATIVE", "DEFAULT_OUT3_NATIVE",
           "NoCompilerError", "build_native_fmu", "find_compiler", "FMU_NAMES", "FMUS_DIR", "QUADMODEL_DIR", "SUPPORT_FILE",
           "SUPPORT_FILE3", "build_fmu", "SHIPPED_MODULES", "SUPPORTED_FMI_VERSIONS", "default_out"]
