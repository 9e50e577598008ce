"""What the figures of a run and of a sweep share: reading results, decimation, the error norms.

Every results object here is an ``orchestrator.results.recorder.Results`` (``read_results``), or anything
with ``.time``, ``.columns`` and ``[column]`` (an in-memory run, a monolithic reference).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ...core.names import CONTROLLER, FORCE_CHAIN, PLANT, PRACTICAL_INSTANCES
from ...results.recorder import Results
from ...results.store import read_results as read_store, results_file
from . import FORMATS

__all__ = ["MAX_POINTS", "FORCE_LABELS", "FORCE_STAGES", "read_results", "as_results", "instance_names", "decimate",
           "stride", "plot_line", "norm", "is_practical", "position_error", "orientation_error_norm", "save_figure",
           "check_format", "scenario_name"]

#: Points a drawn line keeps at most (``decimate``): 3000 min/max bins, more than the pixel
#: columns of the widest figure (16 in at 150 dpi, 2400 px), so a decimated line draws as the
#: whole one does (tests/test_plots.py compares the pixels) at a fraction of matplotlib's cost
#: for a noisy 30000-sample signal.
MAX_POINTS = 6_000
# How the figures name the rotor forces at each stage of the Fig. 8 chain, and at the plant's input.
FORCE_LABELS = {CONTROLLER: "commanded (controller)", "saturation": "saturated", "lag": "actuator (lag)",
                "wind": "with wind (plant input)", PLANT: "plant input"}
FORCE_STAGES = tuple((instance, FORCE_LABELS[instance]) for instance in (*FORCE_CHAIN, PLANT))


def read_results(path, columns=None) -> Results:
    """Read the time series of a run: a results.csv or results.parquet, or the one in a folder.

    Parameters
    ----------
    path : str or os.PathLike
        A results file, or a run folder holding one (results.parquet is preferred).
    columns : iterable of str, optional
        Keep only these columns (and time); unknown names are ignored (callers check with ``in``).
        Default: all.

    Returns
    -------
    Results
        The recorded columns, without metrics (the figures do not read metrics.json).
    """
    path = Path(path)
    if path.is_dir():
        path = results_file(path) or path / "results.csv"
    time, names, data = read_store(path, columns)
    return Results(time, names, data)


def as_results(res) -> Results:
    """``res`` as a ``Results``: itself, or a copy of the columns of any results-like object.

    Parameters
    ----------
    res : Results or object
        Recorded results, or anything with ``.time``, ``.columns`` and ``[column]``.

    Returns
    -------
    Results
        ``res`` itself when it is one, else its columns copied into one.
    """
    if isinstance(res, Results):
        return res
    time = np.asarray(res.time, dtype=float)
    columns = list(res.columns)
    data = np.column_stack([res[c] for c in columns]) if columns else np.zeros((len(time), 0))
    return Results(time, columns, data)


def instance_names(res) -> set[str]:
    """The instances that have columns in ``res``.

    Parameters
    ----------
    res : Results
        Recorded results (anything with ``.columns`` of ``<instance>.<variable>`` names).

    Returns
    -------
    set of str
        The ``<instance>`` parts of the column names.
    """
    return {c.split(".", 1)[0] for c in res.columns}


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Min/max envelope decimation to at most about ``max_points`` points, in time order.

    Every bin of samples keeps its smallest and its largest value, so spikes and extremes
    survive; NaN samples are passed over.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, increasing.
    y : numpy.ndarray
        Values at ``t``.
    max_points : int, optional
        Upper bound of the points kept (about; default ``MAX_POINTS``).

    Returns
    -------
    tuple of numpy.ndarray
        ``(t, y)`` decimated (the inputs themselves when short enough).
    """
    n = t.size
    if n <= max_points:
        return t, y
    bins = max(1, max_points // 2)
    k = int(math.ceil(n / bins))
    full = (n // k) * k
    block = y[:full].reshape(-1, k)
    low = np.argmin(np.where(np.isnan(block), np.inf, block), axis=1)
    high = np.argmax(np.where(np.isnan(block), -np.inf, block), axis=1)
    offsets = np.arange(block.shape[0]) * k
    index = np.sort(np.concatenate([offsets + low, offsets + high]))
    index = np.unique(np.concatenate([index, np.arange(full, n)]))
    return t[index], y[index]


def stride(n: int, max_points: int = MAX_POINTS) -> slice:
    """The slice that thins ``n`` samples to at most ``max_points`` by a constant stride (3-D paths).

    Parameters
    ----------
    n : int
        Number of samples.
    max_points : int, optional
        Most points kept (default ``MAX_POINTS``).

    Returns
    -------
    slice
        ``slice(None, None, k)``.
    """
    return slice(None, None, max(1, int(math.ceil(n / max_points))))


def plot_line(ax, t, y, *args, log=False, **kwargs):
    """``ax.plot`` of a decimated line (``decimate``).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    t, y : array_like
        Sample times and values.
    *args
        Passed on to ``ax.plot`` (a format string).
    log : bool, optional
        Values <= 0 are left out (for a logarithmic axis).
    **kwargs
        Passed on to ``ax.plot``.

    Returns
    -------
    list of matplotlib.lines.Line2D
        What ``ax.plot`` returns.
    """
    y = np.asarray(y, float)
    if log:
        y = np.where(y > 0, y, np.nan)
    td, yd = decimate(np.asarray(t, float), y)
    return ax.plot(td, yd, *args, **kwargs)


def norm(*parts: np.ndarray) -> np.ndarray:
    """Euclidean norm of vector components given as arrays, sample by sample.

    Parameters
    ----------
    *parts : numpy.ndarray
        The components, of one shape.

    Returns
    -------
    numpy.ndarray
        sqrt(sum of the squared components).
    """
    return np.sqrt(sum(p ** 2 for p in parts))


def is_practical(res) -> bool:
    """Whether a run has an instance of the practical conditions (``domain.PRACTICAL_INSTANCES``).

    Parameters
    ----------
    res : Results
        Recorded results (``orchestrator.results.recorder.Results``, or anything with ``.time``,
        ``.columns``, ``[column]`` and ``in``).

    Returns
    -------
    bool
        True for a saturation, lag, wind or sensor instance in the columns.
    """
    return bool(set(instance_names(res)) & set(PRACTICAL_INSTANCES))


def position_error(res):
    """The position error p~ = p_d - p, by component [m].

    The true error when a sensor is in the loop (the controller sees the measured position),
    else the controller's own ``ex``, ``ey``, ``ez``.

    Parameters
    ----------
    res : Results
        Recorded results (``orchestrator.results.recorder.Results``, or anything with ``.time``,
        ``.columns``, ``[column]`` and ``in``).

    Returns
    -------
    list of numpy.ndarray
        The x, y and z components.

    Raises
    ------
    KeyError
        The columns needed are absent.
    """
    true = all(f"plant.{a}" in res and f"trajectory.{a}_d" in res for a in "xyz")
    if all(f"controller.e{a}" in res for a in "xyz") and not ("sensor" in instance_names(res) and true):
        return [res[f"controller.e{a}"] for a in "xyz"]
    return [res[f"trajectory.{a}_d"] - res[f"plant.{a}"] for a in "xyz"]


def orientation_error_norm(res):
    """The norm of the orientation error ||η~|| [rad].

    The true ||η_d - η|| when a sensor is in the loop, else the controller's ``z_norm``.

    Parameters
    ----------
    res : Results
        Recorded results (``orchestrator.results.recorder.Results``, or anything with ``.time``,
        ``.columns``, ``[column]`` and ``in``).

    Returns
    -------
    numpy.ndarray
        ||η~|| at every sample.

    Raises
    ------
    KeyError
        The columns needed are absent.
    """
    true = all(c in res for c in ("controller.phi_d", "controller.theta_d", "trajectory.psi_d", "plant.phi"))
    if "controller.z_norm" in res and not ("sensor" in instance_names(res) and true):
        return res["controller.z_norm"]
    return norm(res["controller.phi_d"] - res["plant.phi"], res["controller.theta_d"] - res["plant.theta"],
                 res["trajectory.psi_d"] - res["plant.psi"])


def save_figure(fig: Figure, path: Path) -> Path:
    """Write a figure (its folder created), at 150 dpi.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : pathlib.Path
        The file; its suffix gives the format.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path


def check_format(fmt: str) -> str:
    """A figure format, normalised (lower case, no dot) and checked.

    Parameters
    ----------
    fmt : str
        ``png``, ``svg`` or ``pdf`` (any case, with or without a leading dot).

    Returns
    -------
    str
        The format.

    Raises
    ------
    ValueError
        ``fmt`` is not one of ``FORMATS``.
    """
    fmt = fmt.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
    return fmt


def scenario_name(folder: Path) -> str:
    """The name of the scenario of a run or sweep folder, for the figure titles.

    Parameters
    ----------
    folder : pathlib.Path
        The folder.

    Returns
    -------
    str
        The ``"scenario"`` of its metrics.json or summary.json, else the folder's name.
    """
    for name in ("metrics.json", "summary.json"):
        try:
            data = json.loads((folder / name).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and isinstance(data.get("scenario"), str):
            return data["scenario"]
    return folder.resolve().name


