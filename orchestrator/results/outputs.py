"""Output folders that tell the truth: a new run into a used folder leaves no stale file.

A run (``run``, ``reference``) writes ``RUN_FILES`` and its figures into ``figures/``; a sweep
(``sweep``, ``robustness``, ``paper``) writes ``SWEEP_FILES``, one subfolder per point (a run
folder) and ``figures/``. A new run into a folder that holds an earlier one replaces the files
of the same names (each atomically: the older complete file stays until the new one is
complete), but would leave the earlier files it does not write (the figures 9 and 11 of a
practical run beside a new ideal run, the points of a larger grid beside a smaller one)
looking like its own. So the commands take a ``snapshot`` of what an earlier run of this
program wrote there before they start, and ``remove_stale`` at their end removes each of
those files (and point folders) that the new run did not write again, but only when the new
run did record itself (its metrics.json, summary or report is new): a run that failed to
write anything (a full disk) leaves the earlier run whole.

Only the names this program writes are touched: a user's own files (notes, an SSP export)
stay. ``sweep --resume`` takes no snapshot: it completes the sweep it finds.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["RUN_FILES", "SWEEP_FILES", "FIGURE_SUFFIXES", "RECORDS", "Snapshot", "snapshot", "remove_stale",
           "is_run_folder"]

#: the files of a run folder
RUN_FILES = ("results.csv", "results.parquet", "metrics.json", "parameters.json", "flight.gif", "flight.mp4")
#: the files of a sweep folder
SWEEP_FILES = ("summary.csv", "summary.parquet", "summary.json", "decay_table.md", "robustness.json",
               "robustness.md", "report.md", "report.html")
#: the suffixes of the figure files in figures/
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")
#: a new one of these in the folder means the new run recorded itself
RECORDS = ("metrics.json", "summary.json", "summary.csv", "robustness.json", "report.md")


def is_run_folder(folder: str | os.PathLike) -> bool:
    """Whether a folder holds a run of this program (metrics.json or parameters.json).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder.

    Returns
    -------
    bool
    """
    folder = Path(folder)
    return (folder / "metrics.json").is_file() or (folder / "parameters.json").is_file()


def _stamp(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_ino, st.st_mtime_ns


@dataclass
class Snapshot:
    """What an earlier run wrote into a folder (``snapshot``), to be compared at the end.

    Parameters
    ----------
    folder : pathlib.Path
        The output folder.
    files : dict
        ``{path: (inode, mtime_ns)}`` of the earlier run's files.
    points : dict
        ``{point folder: (inode, mtime_ns) of its record}`` of an earlier sweep's point folders.
    records : dict
        ``{path: stamp or None}`` of the folder's ``RECORDS`` before the run.
    """

    folder: Path
    files: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)
    records: dict = field(default_factory=dict)


def _record_of(folder: Path) -> Path:
    return folder / "metrics.json" if (folder / "metrics.json").is_file() else folder / "parameters.json"


def _collect(folder: Path, shot: Snapshot, sweep: bool, depth: int) -> None:
    for name in RUN_FILES + (SWEEP_FILES if sweep else ()):
        path = folder / name
        if path.is_file():
            shot.files[path] = _stamp(path)
    figures = folder / "figures"
    if figures.is_dir():
        for path in figures.iterdir():
            if path.is_file() and path.suffix.lower() in FIGURE_SUFFIXES:
                shot.files[path] = _stamp(path)
    if not sweep or depth == 0:
        return
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and p.name != "figures"):
        if is_run_folder(sub):
            shot.points[sub] = _stamp(_record_of(sub))
        else:                                   # a sweep per case (rf/, helix/) or a paper stage
            _collect(sub, shot, True, depth - 1)


def snapshot(folder: str | os.PathLike, sweep: bool = False) -> Snapshot:
    """Note what an earlier run (or sweep) of this program wrote into ``folder``.

    Parameters
    ----------
    folder : str or os.PathLike
        The output folder (need not exist).
    sweep : bool, optional
        The new run is a sweep: also note the summary files and the point folders (two levels
        deep: ``<point>``, ``rf/<point>``, ``<stage>/<point>``).

    Returns
    -------
    Snapshot
        For ``remove_stale``.
    """
    folder = Path(folder)
    shot = Snapshot(folder)
    if folder.is_dir():
        _collect(folder, shot, sweep, depth=2)
    shot.records = {folder / name: _stamp(folder / name) for name in RECORDS}
    return shot


def remove_stale(shot: Snapshot) -> list[Path]:
    """Remove what ``shot`` noted and the new run did not write again.

    Nothing is removed unless the new run recorded itself (one of ``RECORDS`` is new or
    rewritten): a run that could not write leaves the earlier one whole.

    Parameters
    ----------
    shot : Snapshot
        What ``snapshot`` returned before the run.

    Returns
    -------
    list of pathlib.Path
        The files and point folders removed.
    """
    if all(_stamp(path) == stamp for path, stamp in shot.records.items()):
        return []
    removed = []
    for path, stamp in shot.files.items():
        if stamp is not None and _stamp(path) == stamp:
            path.unlink()
            removed.append(path)
    for point, stamp in shot.points.items():
        if stamp is not None and _stamp(_record_of(point)) == stamp:
            shutil.rmtree(point, ignore_errors=True)
            removed.append(point)
    for figures in {p.parent for p in removed if p.parent.name == "figures"}:
        try:
            figures.rmdir()                 # only when nothing is left in it
        except OSError:
            pass
    return removed
