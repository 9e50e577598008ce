"""The command line of the builder: ``python3 build_fmus.py [--only NAME ...] [--out DIR] ...``."""
from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from ..core.errors import BuildError
from . import locations
from .cache import available, build, select
from .locations import DEFAULT_OUT, DEFAULT_OUT3, DEFAULT_OUT3_NATIVE, DEFAULT_OUT_NATIVE, show
from .native import NoCompilerError, find_compiler
from .toolchain import check_fmi

__all__ = ["parser", "main"]


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``build_fmus.py``.

    Returns
    -------
    argparse.ArgumentParser
        Options ``--only``, ``--out``, ``--fmi``, ``--native``, ``--validate`` and ``--list``.
    """
    result = argparse.ArgumentParser(
        prog="build_fmus.py",
        description="Build the quadrotor-fmi FMUs from the scripts in fmus/: FMI 2.0 co-simulation, made with "
                    "pythonfmu 0.7 (--fmi 2, the default), or FMI 3.0 co-simulation, made with pythonfmu3 0.3 "
                    "(--fmi 3). FMUs whose script does not exist yet are skipped.",
        epilog="FMUs: " + ", ".join(f"{name} ({show(path)})" for name, path in locations.FMU_NAMES.items())
               + ". Set SOURCE_DATE_EPOCH to fix generationDateAndTime (default: "
               + ("commit time of git HEAD)." if locations.CHECKOUT_ROOT is not None else
                  "2000-01-01T00:00:00Z outside a source checkout)."),
    )
    result.add_argument("--only", nargs="+", action="extend", metavar="NAME",
                        help="build only these FMUs (names as listed below, case-insensitive)")
    result.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help=f"output folder (default: {show(DEFAULT_OUT)} for FMI 2, {show(DEFAULT_OUT3)} "
                             "for FMI 3)")
    result.add_argument("--fmi", type=int, default=2, metavar="VERSION",
                        help="FMI major version of the FMUs: 2 (default) or 3")
    result.add_argument("--native", action="store_true",
                        help="build native FMUs instead: the blocks' C code (generated from the same Python model) "
                             "and the FMI layer of fmus/native/, compiled with the system C compiler (cc, gcc or "
                             "clang; $CC); no Python at run time; sources/ inside (default folder: "
                             f"{show(DEFAULT_OUT_NATIVE)}, {show(DEFAULT_OUT3_NATIVE)} for FMI 3)")
    result.add_argument("--validate", action="store_true",
                        help="check every built FMU with fmpy.validation.validate_fmu (needs fmpy)")
    result.add_argument("--list", action="store_true", help="list the FMU names and whether their script exists")
    return result


def _check_out(out: Path | None) -> None:
    """BuildError if ``--out`` (or a folder above it) is a file."""
    if out is None:
        return
    for folder in (out, *out.parents):
        if folder.exists() and not folder.is_dir():
            raise BuildError(f"--out {out}: {folder} is a file, not a folder")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the builder's command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 built, 1 the build failed, 2 bad arguments (argparse exits).
    """
    arguments = parser()
    args = arguments.parse_args(argv)
    if args.list:
        for name, present in available().items():
            print(f"{name:<12} {show(locations.FMU_NAMES[name]):<24} {'present' if present else 'missing'}")
        return 0
    try:
        check_fmi(args.fmi)
        select(args.only, require_sources=False)
        _check_out(args.out)
    except BuildError as error:
        arguments.error(str(error))
    if args.native:
        try:
            find_compiler()
        except NoCompilerError as error:
            print(f"error: --native: {error}", file=sys.stderr)
            return 2
    if args.validate:
        try:
            from fmpy.validation import validate_fmu
        except ImportError:
            print("error: --validate needs fmpy: pip install fmpy", file=sys.stderr)
            return 1
    try:
        _, missing = select(args.only, require_sources=args.only is not None)
        for name in missing:
            print(f"skipped {name}: {show(locations.FMU_NAMES[name])} does not exist yet")
        built = build(args.only, args.out, args.fmi, native=args.native)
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
        print(f"built {show(path)} ({path.stat().st_size // 1024} kB)")
        if args.validate:
            problems = validate_fmu(str(path))
            for problem in problems:
                print(f"  problem: {problem}")
            status = status or (1 if problems else 0)
    if not built:
        print("nothing built: no FMU script exists yet")
    return status
