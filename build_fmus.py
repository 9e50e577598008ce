"""Build the project's FMUs into ``build/fmus/`` (FMI 2.0 co-simulation, pythonfmu 0.7) or,
with ``--fmi 3``, into ``build/fmus3/`` (FMI 3.0 co-simulation, pythonfmu3 0.3).

Usage::

    python3 build_fmus.py [--only NAME ...] [--out DIR] [--fmi 2|3] [--validate] [--list]

A thin entry point over the package :mod:`orchestrator.fmubuild`, which holds the builder
(one module per concern: sources and hashing, modelDescription.xml, the deterministic
archive, the cache and ``ensure_built``). Its public names are re-exported here, so
``import build_fmus; build_fmus.ensure_built()`` keeps working; the package's docstring
says where the FMU sources are found and where the FMUs go.
"""
import sys

from orchestrator.fmubuild import *  # noqa: F401,F403  (the builder's public API)
from orchestrator.fmubuild import __all__, main  # noqa: F401

if __name__ == "__main__":
    sys.exit(main())
