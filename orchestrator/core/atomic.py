"""Files that are either complete or absent: written under a temporary name, then renamed.

``os.replace`` is atomic on POSIX and Windows within one file system, so a reader (or a run
that resumes) never sees a half-written results.csv, metrics.json or summary, whatever
stopped the writer: a full disk, a signal, a crash. The temporary file sits in the target's
folder (same file system) and is removed if writing fails; an older complete file of the
same name stays in place until the new one is complete. The file gets the mode a plain
``open()`` would give it (0o666 without the umask), as every other file of a run.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator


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
