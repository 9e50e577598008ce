"""The stepping kernel's shared library: compiled from ``kernel.c`` at first use, loaded with ctypes.

The library is built with the system C compiler (``orchestrator.fmubuild.native.find_compiler``:
``$CC``, else ``cc``, ``gcc`` or ``clang``, the rule the native FMUs are built by) into
the build folder next to the FMUs (``<checkout>/build/kernel`` in a source checkout, the user
cache folder's ``kernel`` when installed, see ``orchestrator.fmubuild.locations``), under a
name that carries the hash of the source, the compiler and its flags, so a changed source is
rebuilt. Concurrent runs (a sweep's workers, two runs on a fresh checkout) compile it once and
never load a half-written file: the check-then-compile holds the folder's build lock
(``orchestrator.core.atomic.build_lock``) and the library is compiled to a temporary name and
renamed into place. ``load`` returns the library, or raises
``KernelUnavailable`` saying why there is none (no compiler, a failed compilation), which
the master reports in metrics.json before running its Python loop.
"""
from __future__ import annotations

import ctypes
import hashlib
import subprocess
from pathlib import Path

from ...core.atomic import build_lock, temporary_path
from ...fmubuild.locations import DEFAULT_OUT
from ...fmubuild.native import NoCompilerError, find_compiler

__all__ = ["SOURCE", "FLAGS", "KernelUnavailable", "compiler", "library_path", "load"]

#: The kernel's C source.
SOURCE = Path(__file__).resolve().with_name("kernel.c")
#: The compiler flags: no fused multiply-add (numpy rounds every product), no fast-math.
FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared", "-Wall")
#: The kernel version kernel.c reports (``qk_version``); the Python side's structures match it.
VERSION = 1

_loaded: dict[Path, ctypes.CDLL] = {}


class KernelUnavailable(RuntimeError):
    """There is no stepping kernel to load (the message says why)."""


def compiler() -> list[str] | None:
    """The C compiler command the kernel is built with.

    Returns
    -------
    list of str or None
        ``orchestrator.fmubuild.native.find_compiler()`` (``$CC`` with its own arguments, else
        cc, gcc or clang on the PATH); None if none is found.
    """
    try:
        return find_compiler()
    except NoCompilerError:
        return None


def _build_dir() -> Path:
    return DEFAULT_OUT.parent / "kernel"


def library_path(cc: list[str]) -> Path:
    """Where the library compiled by ``cc`` from today's source lives.

    Parameters
    ----------
    cc : list of str
        The compiler command.

    Returns
    -------
    pathlib.Path
        ``<build>/kernel/qkernel-<hash>.so``, the hash over the source, the compiler path and
        the flags.
    """
    digest = hashlib.sha256(SOURCE.read_bytes())
    digest.update("\0".join((*cc, *FLAGS)).encode())
    return _build_dir() / f"qkernel-{digest.hexdigest()[:16]}.so"


def _compile(cc: list[str], out: Path) -> None:
    try:
        with build_lock(out.parent):
            if out.is_file():         # another process compiled it while this one waited
                return
            with temporary_path(out) as tmp:
                done = subprocess.run([*cc, *FLAGS, "-o", str(tmp), str(SOURCE), "-lm"], capture_output=True,
                                      text=True)
                if done.returncode != 0:
                    raise KernelUnavailable(f"{Path(cc[0]).name} failed on {SOURCE.name}: "
                                            f"{(done.stderr or done.stdout).strip()[-400:]}")
    except OSError as exc:
        raise KernelUnavailable(f"cannot build the kernel into {out.parent}: {exc}") from None


def load() -> ctypes.CDLL:
    """The kernel library, compiled first if needed (once per process).

    Returns
    -------
    ctypes.CDLL
        With ``qk_run_steps`` and the size functions typed.

    Raises
    ------
    KernelUnavailable
        No C compiler, the compilation failed, or the library does not match this package.
    """
    cc = compiler()
    if cc is None:
        raise KernelUnavailable("no C compiler found (cc, gcc or clang on the PATH, or $CC)")
    path = library_path(cc)
    if path in _loaded:
        return _loaded[path]
    if not path.is_file():
        _compile(cc, path)
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        raise KernelUnavailable(f"cannot load {path}: {exc}") from None
    lib.qk_run_steps.argtypes = [ctypes.c_void_p]
    lib.qk_run_steps.restype = ctypes.c_int
    for name in ("qk_sizeof_run", "qk_sizeof_op", "qk_sizeof_entry"):
        getattr(lib, name).restype = ctypes.c_int64
    lib.qk_version.restype = ctypes.c_int
    if lib.qk_version() != VERSION:
        raise KernelUnavailable(f"{path.name} is version {lib.qk_version()}, this package needs {VERSION}")
    _loaded[path] = lib
    return lib
