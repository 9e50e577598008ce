"""One owner per output folder: a lock held while a command writes into the folder.

Two runs started on the same ``--out`` would write over each other's files, and one of them would
be lost without a word. ``lock(folder)`` takes an exclusive ``fcntl.flock`` on the file
``.lock`` in the folder and writes the process id into it; a second process that asks for the
same folder gets :class:`FolderBusy` (exit status 2), naming the owner's pid. The lock goes with
its process: the kernel frees it when the process ends, however it ends (SIGKILL included), so a
stale ``.lock`` file never blocks anyone. ``release()`` (the command line calls it when a
command ends) frees it and removes the file.

Within one process the lock is re-entrant: asking again for a folder this process holds is a
no-op. Where there is no ``fcntl`` (Windows) nothing is locked.
"""
from __future__ import annotations

import atexit
import os
from pathlib import Path

try:
    import fcntl
except ImportError:           # pragma: no cover - not POSIX
    fcntl = None

__all__ = ["LOCK_NAME", "FolderBusy", "lock", "release", "owner"]

#: The lock file's name inside the output folder.
LOCK_NAME = ".lock"

_held: dict[Path, int] = {}      # folder (resolved) -> the open lock file's descriptor


class FolderBusy(Exception):
    """Another process owns the output folder; the message names the folder and its pid.

    Parameters
    ----------
    folder : pathlib.Path
        The folder.
    pid : int or None
        The owner's process id (None if it could not be read).
    option : str
        The option that named the folder (``--out``).

    Attributes
    ----------
    folder, pid
        As given.
    """

    def __init__(self, folder: Path, pid: int | None, option: str = "--out"):
        self.folder, self.pid = folder, pid
        who = f"process {pid}" if pid is not None else "another process"
        super().__init__(f"{option} {folder} is in use by {who} (a run or sweep writing there); "
                         f"wait for it to end or choose another folder")


def owner(folder: str | os.PathLike) -> int | None:
    """The pid written in ``folder``'s lock file (whether or not that process still holds it).

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder.

    Returns
    -------
    int or None
        The pid, None without a readable lock file.
    """
    try:
        return int((Path(folder) / LOCK_NAME).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def lock(folder: str | os.PathLike, option: str = "--out") -> Path:
    """Take the lock of ``folder`` (which must exist) for this process, until ``release``.

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder.
    option : str, optional
        The option that named it, for the message (default ``"--out"``).

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    FolderBusy
        If another process holds it.
    OSError
        If the lock file cannot be created.
    """
    folder = Path(folder)
    key = folder.resolve()
    if fcntl is None or key in _held:
        return folder
    path = key / LOCK_NAME
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise FolderBusy(folder, owner(key), option) from None
        except BaseException:
            os.close(fd)
            raise
        try:        # the owner before us may have removed the file after we opened it: then again
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    if not _held:
        atexit.register(release)
    _held[key] = fd
    return folder


def release(folder: str | os.PathLike | None = None) -> None:
    """Free the lock of ``folder`` (default: every folder this process holds) and remove its file.

    Parameters
    ----------
    folder : str or os.PathLike, optional
        The folder; None: all.
    """
    keys = list(_held) if folder is None else [Path(folder).resolve()]
    for key in keys:
        fd = _held.pop(key, None)
        if fd is None:
            continue
        try:
            os.unlink(key / LOCK_NAME)      # while still holding it (see ``lock``'s inode check)
        except OSError:
            pass
        os.close(fd)
