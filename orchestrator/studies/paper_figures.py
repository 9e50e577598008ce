"""The paper report's figures, drawn ahead in parallel worker processes.

The report (``paper.run_paper``) draws the figures of five folders: the ideal flight, the ε
grid, the two practical flights and the practical grid (drawn per trajectory). Drawing them is
matplotlib's work, tens of seconds of one core for the full version, and the figures of one
folder do not depend on another's. ``FiguresAhead`` starts every folder's drawing at once on a
pool of worker processes (a fork server where the platform has one, else spawn: a child
without the parent's threads or loaded FMUs), and then answers the report's ``plot_run`` /
``plot_sweep`` calls with what was drawn, in the order the report asks. The figures are the
same files the report drew itself before; an exception of a drawing is raised where the report
asks for that folder's figures.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

__all__ = ["FiguresAhead"]


def _draw(drawing: str, folder: str, fmt: str) -> list[Path]:
    """``plot_run`` or ``plot_sweep`` of one folder (in a worker process)."""
    from ..views import plots

    return (plots.plot_run if drawing == "run" else plots.plot_sweep)(Path(folder), fmt)


class FiguresAhead:
    """``plot_run`` / ``plot_sweep`` of known folders, started ahead on worker processes.

    Parameters
    ----------
    runs : list of pathlib.Path
        Run folders (``plot_run``).
    sweeps : list of pathlib.Path
        Sweep folders (``plot_sweep``; one whose points sit a level deeper is split into its
        parts, ``plots.sweep_parts``, drawn side by side).
    fmt : str
        Figure format.
    workers : int
        Worker processes (at most one per folder); 1 draws in this process, when asked.
    """

    def __init__(self, runs: list[Path], sweeps: list[Path], fmt: str, workers: int):
        from ..views import plots

        self.plots = plots
        self.fmt = fmt
        self.parts = {Path(s): plots.sweep_parts(s) for s in sweeps}
        jobs = [("run", Path(r)) for r in runs] + [("sweep", p) for parts in self.parts.values() for p in parts]
        self.futures: dict[tuple[str, Path], Future] = {}
        self.pool = None
        workers = min(workers, len(jobs))
        if workers > 1:
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method))
            self.futures = {(drawing, path): self.pool.submit(_draw, drawing, str(path), fmt) for drawing, path in jobs}

    def _get(self, drawing: str, path: Path, fmt: str) -> list[Path]:
        future = self.futures.get((drawing, Path(path)))
        if future is None or fmt != self.fmt:
            return (self.plots.plot_run if drawing == "run" else self.plots.plot_sweep)(path, fmt)
        return future.result()

    def plot_run(self, path, fmt: str = "png") -> list[Path]:
        """The figures of one run folder (``views.plots.plot_run``), drawn ahead if it was known.

        Parameters
        ----------
        path : pathlib.Path
            The run folder.
        fmt : str, optional
            Figure format.

        Returns
        -------
        list of pathlib.Path
            The files written.
        """
        return self._get("run", path, fmt)

    def plot_sweep(self, path, fmt: str = "png") -> list[Path]:
        """The figures of one sweep folder (``views.plots.plot_sweep``), drawn ahead if it was known.

        Parameters
        ----------
        path : pathlib.Path
            The sweep folder.
        fmt : str, optional
            Figure format.

        Returns
        -------
        list of pathlib.Path
            The files written, part by part as ``plot_sweep`` orders them.
        """
        parts = self.parts.get(Path(path))
        if parts is None or fmt != self.fmt or parts == [Path(path)]:
            return self._get("sweep", path, fmt)
        return [p for part in parts for p in self._get("sweep", part, fmt)]

    def close(self) -> None:
        """Stop the worker processes (the drawings not yet started are cancelled)."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


def figure_workers(workers: int | None) -> int:
    """The processes that draw the report's figures: ``workers``, at most this machine's CPUs.

    Parameters
    ----------
    workers : int or None
        The paper's ``--workers`` (None: the number of CPUs).

    Returns
    -------
    int
        At least 1.
    """
    cpus = os.cpu_count() or 1
    return max(1, min(workers or cpus, cpus))
