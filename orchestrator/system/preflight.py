"""Checks made before a flight starts, so that it is not lost at its end.

- ``check_output_dir``: the output folder can be created and written (not a file, not
  read-only), before any FMU is loaded, and no other process writes there (``outlock``).
- ``recording_problem``: the recording (``rows x columns x 8`` bytes of float64, as the
  master preallocates it) fits in the memory available; a stop time of 1e12 s is refused
  with the numbers instead of failing in numpy.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..core import outlock

#: refuse a recording larger than this fraction of the available memory
MEMORY_FRACTION = 0.5
#: note a recording (results.csv about 2.5 times as large) above this many bytes
LARGE_RECORDING = 1 << 30


#: the folders check_output_dir created in this process, parents first (discard_created_folders)
_CREATED: list[Path] = []


def discard_created_folders() -> list[Path]:
    """Remove the folders ``check_output_dir`` created that are still empty, deepest first.

    For a command that stops on a configuration error after checking its output folder: it
    leaves no empty ``runs/<name>/`` behind.

    Returns
    -------
    list of pathlib.Path
        The folders removed.
    """
    removed = []
    while _CREATED:
        folder = _CREATED.pop()
        try:
            folder.rmdir()           # only an empty folder
        except OSError:
            continue
        removed.append(folder)
    return removed


def forget_created_folders() -> None:
    """Keep the folders ``check_output_dir`` created (a command that went on to use them)."""
    _CREATED.clear()


class OutputError(Exception):
    """The output folder cannot be used; the message names it and says why."""


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create ``path`` (with parents), check that a file can be written in it, and lock it.

    The lock (``outlock.lock``) is this process's until ``outlock.release`` (the command line
    releases it when the command ends) or the process ends.

    Parameters
    ----------
    path : str or os.PathLike
        The output folder.
    option : str, optional
        The command-line option or setting that named it, for the message (default ``"--out"``).

    Returns
    -------
    pathlib.Path
        ``path``, created.

    Raises
    ------
    OutputError
        Naming ``option`` and the path: it or one of its parents is a file, it cannot be
        created or written (permissions, read-only file system, ...), or another process owns
        it (the message names its pid).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{option} {out} is a file, not a folder")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{option} {out}: {parent} is a file, not a folder")
    missing = [p for p in (out, *out.parents) if not p.exists()]
    try:
        out.mkdir(parents=True, exist_ok=True)
        _CREATED.extend(reversed(missing))
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise OutputError(f"{option} {out} cannot be written: {exc.strerror or exc}") from None
    try:
        outlock.lock(out, option)
    except outlock.FolderBusy as exc:
        raise OutputError(str(exc)) from None
    except OSError as exc:
        raise OutputError(f"{option} {out} cannot be locked: {exc.strerror or exc}") from None
    return out


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation.

    Returns
    -------
    int or None
        MemAvailable of /proc/meminfo, else the available physical pages times the page size
        (``os.sysconf``), else None.
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def recording_rows(n_steps: int, steps_per_output: int) -> int:
    """Rows the master records: every ``steps_per_output`` steps, the start and the stop time.

    Parameters
    ----------
    n_steps : int
        Communication steps of the run.
    steps_per_output : int
        Steps between two recorded rows (>= 1).

    Returns
    -------
    int
        ``n_steps // steps_per_output + 1``, plus one when the stop time is not on the output grid.
    """
    return n_steps // steps_per_output + 1 + (1 if n_steps % steps_per_output else 0)


def _size(n: float) -> str:
    for unit, scale in (("TB", 1 << 40), ("GB", 1 << 30), ("MB", 1 << 20)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1024:.3g} kB"


def recording_problem(n_steps: int, steps_per_output: int, columns: int,
                      memory: int | None = None) -> tuple[str | None, str | None]:
    """Whether a recording of ``columns`` outputs (plus time) fits in memory.

    The recording needs ``rows x (columns + 1) x 8`` bytes (float64), with ``rows`` from
    ``recording_rows``.

    Parameters
    ----------
    n_steps : int
        Communication steps of the run.
    steps_per_output : int
        Steps between two recorded rows (>= 1).
    columns : int
        Recorded outputs, time not counted.
    memory : int, optional
        Bytes available; default ``available_memory()`` (no check when that is None).

    Returns
    -------
    problem : str or None
        The text of a refusal if the recording needs more than ``MEMORY_FRACTION`` of ``memory``,
        else None.
    note : str or None
        A warning text if it needs more than ``LARGE_RECORDING`` bytes (and is not refused), else None.
    """
    rows = recording_rows(n_steps, steps_per_output)
    need = rows * (columns + 1) * 8
    memory = available_memory() if memory is None else memory
    what = f"recording {rows:,} rows x {columns + 1} columns needs {_size(need)}"
    if memory is not None and need > MEMORY_FRACTION * memory:
        return (f"experiment: {what} of memory, more than {MEMORY_FRACTION:.0%} of the {_size(memory)} "
                f"available; shorten stop_time, raise output_interval or record fewer outputs "
                f"(experiment.record)"), None
    if need > LARGE_RECORDING:
        return None, f"experiment: {what} of memory (results.csv about {_size(2.6 * need)})"
    return None, None
