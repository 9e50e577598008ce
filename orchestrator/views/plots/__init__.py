"""Figures of a run and of a sweep, like the paper's Figs. 3-7 and 9-11 (matplotlib).

Figures are built on ``matplotlib.figure.Figure`` objects (rendered by the Agg canvas for
PNG; no pyplot, no global state), so worker processes and tests can draw in parallel. Every
``figure_*`` builder returns its Figure for inspection; ``plot_run``, ``plot_sweep`` and
``plot_heatmap`` write files and return their paths. ``fmt`` is ``png`` (default), ``svg`` or
``pdf``. Lines with more than 20 000 points are decimated by a min/max envelope per bin, which
keeps every spike and extreme (3-D paths are thinned by stride).

Run folder (read by ``plot_run``)::

    <run>/results.csv      "time" then "<instance>.<variable>" columns (header line, comma separated),
                           or results.parquet with the same columns (orchestrator.results.store)
    <run>/metrics.json     optional; its "scenario" key (if any) names the run in the titles
    <run>/figures/         written here: fig3_path, fig4_errors, fig5_fast_states,
                           fig6_time_scales, fig7_thrust_torques, and for practical runs (a
                           saturation, lag, wind or sensor instance) fig9_path_speed,
                           fig11_rotor_forces and (runs of 20 s or more) fig11_rotor_forces_zoom
                           (5 s from the start of the RMS window). A figure whose columns are
                           absent is skipped.

Sweep folder (read by ``plot_sweep``)::

    <sweep>/summary.json or summary.csv    optional (see below)
    <sweep>/<point>/results.csv            one subfolder per grid point (any folder name); or
                                           results.parquet
    <sweep>/<point>/parameters.json        {"controller.eps1": 0.4, "controller.eps2": 1.5, ...}
    <sweep>/<point>/metrics.json           compute() output; may hold "parameters": {...} instead
    <sweep>/figures/                       written here

A point's parameters are taken from the first source that has them: its ``parameters.json``;
the ``"parameters"`` key of its ``metrics.json``; the sweep's ``summary.json`` (a list of
points, or ``{"points": [...]}``, each a dict with the folder under ``"dir"``, ``"folder"``,
``"path"``, ``"name"`` or ``"point"`` and its values under ``"parameters"`` or as flat keys
containing a dot); the sweep's ``summary.csv`` (a folder column of the same names, parameters
being the columns whose name contains a dot); finally ``name=value`` pairs in the folder name
(``controller.eps1=0.4_controller.eps2=1.5``). Parameter names are the ``--grid`` names
(``instance.parameter``). A sweep whose points sit one level deeper
(``<sweep>/rf/<point>/results.csv``, ``<sweep>/helix/...``) is drawn per subfolder, into
``<sweep>/<sub>/figures/``.

Sweep figures: ``sweep_errors`` (Fig. 4-like: ||p~|| and ||eta~|| over time) and
``sweep_time_scales`` (Figs. 5-6-like: ||x||, ||z||, ||y||), one column per varied parameter
(at most two, seeds excluded), one colour per value of that parameter (for practical sweeps,
noisy, as a 1 s moving RMS); and, when two parameters span a grid, ``heatmap_<metric>`` maps
of the main metrics of ``metrics.json`` (mean over the points of a cell, e.g. over seeds) and,
for practical sweeps, ``sweep_grid_rms``: the RMS of those five quantities over the RMS window
at every grid point, breakdowns marked.

Modules: ``common`` (reading results, decimation, the error norms), ``run_figures`` (one run)
and ``sweep_figures`` (a sweep). Their public names are importable from ``orchestrator.views.plots``;
they are loaded on first use, so that ``FORMATS`` (the command line's ``--format`` choices)
costs no matplotlib import.
"""
from __future__ import annotations

import importlib

FORMATS = ("png", "svg", "pdf")

_MODULES = {
    "common": ("MAX_POINTS", "FORCE_LABELS", "FORCE_STAGES", "Results", "read_results", "as_results",
               "instance_names", "decimate"),
    "run_figures": ("figure_path", "figure_errors", "figure_fast_states", "figure_time_scales",
                    "figure_thrust_torques", "figure_practical_path", "FORCE_VIEW_MARGIN", "ZOOM_SECONDS",
                    "figure_rotor_forces", "figure_rotor_forces_zoom", "RUN_FIGURES", "plot_run"),
    "sweep_figures": ("HEATMAP_METRICS", "PRACTICAL_SMOOTHING", "discover_points", "sweep_parts", "varied_parameters",
                      "SWEEP_QUANTITIES", "moving_rms", "figure_sweep_overlay", "figure_heatmap", "plot_heatmap",
                      "GRID_QUANTITIES", "figure_sweep_grid", "plot_sweep"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = ["FORMATS", *_HOME]


def __getattr__(name: str):
    """The public names of the submodules, imported on first use (PEP 562).

    Parameters
    ----------
    name : str
        The attribute asked for.

    Returns
    -------
    object
        The submodule's object of that name.

    Raises
    ------
    AttributeError
        ``name`` is none of the package's public names.
    """
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The package's names, the lazily imported ones included.

    Returns
    -------
    list of str
        Sorted names.
    """
    return sorted(set(globals()) | set(__all__))
