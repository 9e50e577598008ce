"""Where FMUs are extracted, and what a run leaves in the process when it is done with them.

* ``extraction_folder``: a fresh ``<temp>/quadrotor-fmi-<pid>-<random>`` folder per instance; the
  first of a process removes those of processes that no longer exist (killed runs).
* ``forget_resources``: pythonfmu's ``resources/`` entries taken off ``sys.path`` again.
"""
from __future__ import annotations

import logging
import os
import shutil
import sys
import tempfile

log = logging.getLogger(__name__)

__all__ = ["extraction_folder", "remove_stale_extractions", "forget_resources"]

_EXTRACTION_PREFIX = "quadrotor-fmi-"
_swept = [False]


def extraction_folder() -> str:
    """A new folder to extract an FMU into, ``<temp>/quadrotor-fmi-<pid>-<random>``.

    The first call of a process also removes the extraction folders that killed runs left
    behind: those named after a process that no longer exists (SIGKILL, a crash: nobody removed
    them).

    Returns
    -------
    str
        The folder (created).
    """
    if not _swept[0]:
        _swept[0] = True
        remove_stale_extractions()
    return tempfile.mkdtemp(prefix=f"{_EXTRACTION_PREFIX}{os.getpid()}-")


def remove_stale_extractions(root: str | None = None) -> list[str]:
    """Remove the ``quadrotor-fmi-<pid>-*`` folders of ``root`` whose process has ended.

    Parameters
    ----------
    root : str, optional
        The folder to look in (default: the temp folder).

    Returns
    -------
    list of str
        The folders removed.
    """
    root = root or tempfile.gettempdir()
    removed = []
    try:
        names = os.listdir(root)
    except OSError:
        return removed
    for name in names:
        if not name.startswith(_EXTRACTION_PREFIX):
            continue
        pid = name[len(_EXTRACTION_PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or _process_exists(int(pid)):
            continue
        path = os.path.join(root, name)
        shutil.rmtree(path, ignore_errors=True)
        if not os.path.exists(path):
            removed.append(path)
    if removed:
        log.info("removed %d extraction folders left by killed runs in %s", len(removed), root)
    return removed


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def forget_resources(unzipdir: str) -> None:
    """Take the extracted FMU's ``resources/`` folder off ``sys.path`` (and the importer cache).

    pythonfmu's binary puts every instance's ``resources/`` on ``sys.path`` and never takes it
    off: a process that flies hundreds of runs (a Dask worker, a notebook) would carry thousands
    of dead entries, scanned by every import. Only entries inside ``unzipdir`` are removed.

    Parameters
    ----------
    unzipdir : str
        The instance's extraction folder.
    """
    root = os.path.join(unzipdir, "")
    stale = [entry for entry in sys.path if isinstance(entry, str) and os.path.join(entry, "").startswith(root)]
    for entry in stale:
        while entry in sys.path:
            sys.path.remove(entry)          # undoes pythonfmu's own addition (tests/test_structure.py)
        sys.path_importer_cache.pop(entry, None)
