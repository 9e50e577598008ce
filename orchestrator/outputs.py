"""Output folders that tell the truth: what a new run into a used folder removes first.

A run (``run``, ``reference``) writes ``RUN_FILES`` and the figures into ``figures/``; a
sweep (``sweep``, ``robustness``, ``paper``'s stages) writes ``SWEEP_FILES``, one subfolder per
point and ``figures/``. Writing a new run into a folder that holds an earlier one would leave
the earlier run's files that the new one does not write (the figures of a 10 s practical run
beside a new 3 s ideal run; the points of a larger grid beside a smaller one) looking like
its own. So the commands remove, before they start, exactly the files an earlier run of
this program wrote there, and nothing else:

- ``clear_run``: ``RUN_FILES`` and the figure files (``*.png``, ``*.svg``, ``*.pdf``) of
  ``figures/`` (the folder itself when it is then empty);
- ``clear_sweep``: ``SWEEP_FILES``, ``figures/`` as above, and every subfolder that is a run
  folder (it holds a metrics.json or parameters.json), also one level deeper (``rf/<point>``).

Other files (a user's notes, an SSP export) are left alone. ``sweep --resume`` clears
nothing: it completes the sweep found there.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["RUN_FILES", "SWEEP_FILES", "FIGURE_SUFFIXES", "clear_run", "clear_sweep", "is_run_folder"]

#: the files of a run folder
RUN_FILES = ("results.csv", "results.parquet", "metrics.json", "parameters.json", "flight.gif", "flight.mp4")
#: the files of a sweep folder
SWEEP_FILES = ("summary.csv", "summary.parquet", "summary.json", "decay_table.md", "robustness.json",
               "robustness.md", "report.md", "report.html")
#: the suffixes of the figure files in figures/
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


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


def _clear_figures(folder: Path, removed: list[Path]) -> None:
    figures = folder / "figures"
    if not figures.is_dir():
        return
    for path in figures.iterdir():
        if path.is_file() and path.suffix.lower() in FIGURE_SUFFIXES:
            path.unlink()
            removed.append(path)
    try:
        figures.rmdir()                  # only when nothing else is in it
    except OSError:
        pass


def clear_run(folder: str | os.PathLike) -> list[Path]:
    """Remove the files an earlier run wrote into ``folder`` (see the module docstring).

    Parameters
    ----------
    folder : str or os.PathLike
        The run folder (need not exist).

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    folder = Path(folder)
    removed: list[Path] = []
    for name in RUN_FILES:
        path = folder / name
        if path.is_file():
            path.unlink()
            removed.append(path)
    _clear_figures(folder, removed)
    return removed


def clear_sweep(folder: str | os.PathLike) -> list[Path]:
    """Remove what an earlier sweep wrote into ``folder``: its summary, figures and point folders.

    Parameters
    ----------
    folder : str or os.PathLike
        The sweep folder (need not exist).

    Returns
    -------
    list of pathlib.Path
        The files and point folders removed.
    """
    folder = Path(folder)
    removed: list[Path] = []
    if not folder.is_dir():
        return removed
    for name in SWEEP_FILES:
        path = folder / name
        if path.is_file():
            path.unlink()
            removed.append(path)
    _clear_figures(folder, removed)
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and p.name != "figures"):
        if is_run_folder(sub):
            shutil.rmtree(sub)
            removed.append(sub)
        elif any(is_run_folder(p) for p in sub.iterdir() if p.is_dir()):      # rf/<point>, helix/<point>
            removed += clear_sweep(sub)
            try:
                sub.rmdir()
            except OSError:
                pass
    return removed
