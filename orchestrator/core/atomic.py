"""Files that are either complete or absent: written under a temporary name, then renamed.

``os.replace`` is atomic on POSIX and Windows within one file system, so a reader (or a run
that resumes) never sees a half-written results.csv, metrics.json or summary, whatever
stopped the writer: a full disk, a signal, a crash. The temporary file sits in the target's
folder (same file system) and is removed if writing fails; an older complete file of the
same name stays in place until the new one is complete. The file gets the mode a plain
``open()`` would give it (0o666 without the umask), as every other file of a run.

``build_lock(folder)`` serialises builds into one folder: a process holds an exclusive
``fcntl.flock`` on ``folder/.build.lock`` while it checks whether an artefact is there and,
if not, builds it, so two processes started at once (two runs on a fresh checkout, two test
workers) build it once; the second waits and then finds it. ``temporary_path(target)`` gives
a tool that writes a file by name (a C compiler's ``-o``) the same complete-or-absent rule.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

try:
    import fcntl
except ImportError:           # pragma: no cover - not POSIX
    fcntl = None

#: The lock file ``build_lock`` holds in the folder it builds into.
BUILD_LOCK_NAME = ".build.lock"


@contextlib.contextmanager
def open_atomic(path: str | os.PathLike, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open ``path`` for writing so that it appears complete or not at all.

    ``with open_atomic(path) as f: ...`` writes to a temporary file in the same folder, flushes and
    fsyncs it, then renames it onto ``path``; if the block raises, the temporary file is removed and
    an existing ``path`` is left as it was.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write; its folder must exist.
    mode : str, optional
        The ``open`` mode of the temporary file: ``"w"`` (text, the default) or ``"wb"``.
    **kwargs
        Passed on to ``os.fdopen`` (``encoding``, ``newline``, ...).

    Yields
    ------
    file object
        The open temporary file.
    """
    target = Path(path)
    fd, temporary = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        os.fchmod(fd, default_mode())       # mkstemp makes it 0600; a file of ours is 0666 & ~umask
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def default_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 without the process's umask bits.

    Returns
    -------
    int
        E.g. 0o644 under umask 022.
    """
    mask = os.umask(0o022)         # read it (there is no other way) and put it back at once
    os.umask(mask)
    return 0o666 & ~mask


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see ``open_atomic``).

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    text : str
        Its whole content.
    """
    with open_atomic(path, "w") as f:
        f.write(text)


@contextlib.contextmanager
def build_lock(folder: str | os.PathLike, name: str = BUILD_LOCK_NAME) -> Iterator[Path]:
    """Hold an exclusive lock on ``folder`` (created if needed) for a check-then-build.

    Blocks until no other process holds it; the kernel frees it when its holder ends, however
    it ends, so a left-over lock file never blocks. Not re-entrant within one process: do not
    nest two ``build_lock`` of one folder. Where there is no ``fcntl`` (Windows) it only
    creates the folder.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder the artefacts are built into.
    name : str, optional
        The lock file's name in it (default ``.build.lock``).

    Yields
    ------
    pathlib.Path
        The folder.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if fcntl is None:         # pragma: no cover - not POSIX
        yield folder
        return
    fd = os.open(folder / name, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield folder
    finally:
        os.close(fd)          # closing the descriptor releases the lock


@contextlib.contextmanager
def temporary_path(target: str | os.PathLike) -> Iterator[Path]:
    """A temporary file name beside ``target`` that becomes ``target`` when the block succeeds.

    For tools that write a file by name (``cc -o``): ``with temporary_path(out) as tmp: run(...,
    "-o", tmp)``; on success ``tmp`` is renamed onto ``target`` (``os.replace``: readers see the
    old file or the complete new one), on an exception it is removed and ``target`` left as it was.

    Parameters
    ----------
    target : str or os.PathLike
        The file to produce; its folder must exist.

    Yields
    ------
    pathlib.Path
        The temporary name (an empty file exists there; the tool may overwrite or replace it).
    """
    target = Path(target)
    fd, temporary = tempfile.mkstemp(prefix=f".{target.stem}.", suffix=target.suffix or ".tmp", dir=target.parent)
    os.close(fd)
    try:
        yield Path(temporary)
        mode = default_mode()
        if os.stat(temporary).st_mode & 0o100:       # the tool made it executable (a linker's output)
            mode |= (mode & 0o444) >> 2
        os.chmod(temporary, mode)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
