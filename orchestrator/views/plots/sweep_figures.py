"""The figures of a sweep (overlays across the grid, metric heat maps, the RMS grid) and ``plot_sweep``."""
from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...results.store import results_file
from .common import (check_format, is_practical, norm, orientation_error_norm, plot_line, position_error,
                     read_results, save_figure, scenario_name)

__all__ = ["HEATMAP_METRICS", "PRACTICAL_SMOOTHING", "discover_points", "sweep_parts", "varied_parameters", "SWEEP_QUANTITIES",
           "moving_rms", "figure_sweep_overlay", "figure_heatmap", "plot_heatmap", "GRID_QUANTITIES",
           "figure_sweep_grid", "plot_sweep"]

HEATMAP_METRICS = {
    "rms_position_error_window": "RMS ||p~|| over the window [m]",
    "t1pct_y": "t1% of ||y|| [s]", "t1pct_z": "t1% of ||z|| [s]", "t1pct_x": "t1% of ||x|| [s]",
    "lambda_y": "λ_y [1/s]", "lambda_z": "λ_z [1/s]",
    "max_force": "max commanded force [N]",
    "saturated_fraction_any": "fraction of time saturated (any rotor)",
    "force_hf_fraction": "power fraction of f_cmd above 5 Hz",
    "force_hf_power": "power of f_cmd above 5 Hz per rotor [N²]",
}


PRACTICAL_SMOOTHING = 1.0   # s, moving-RMS window of the sweep overlays of noisy (practical) runs


_FOLDER_KEYS = ("dir", "folder", "path", "name", "point")


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _flat_parameters(entry: dict) -> dict:
    if isinstance(entry.get("parameters"), dict):
        return dict(entry["parameters"])
    return {k: v for k, v in entry.items() if "." in k}


def _summary_parameters(sweep: Path) -> dict[str, dict]:
    """Folder name -> parameters, from summary.json or summary.csv (if any)."""
    found: dict[str, dict] = {}
    summary = _read_json(sweep / "summary.json")
    if isinstance(summary, dict):
        summary = summary.get("points", summary.get("runs", []))
    if isinstance(summary, list):
        for entry in summary:
            if isinstance(entry, dict):
                folder = next((entry[k] for k in _FOLDER_KEYS if isinstance(entry.get(k), str)), None)
                if folder is not None:
                    found[Path(folder).name] = _flat_parameters(entry)
    if not found and (sweep / "summary.csv").exists():
        with open(sweep / "summary.csv", newline="") as stream:
            for row in csv.DictReader(stream):
                folder = next((row[k] for k in _FOLDER_KEYS if row.get(k)), None)
                if folder is not None:
                    found[Path(folder).name] = {k: v for k, v in row.items() if k and "." in k}
    return found


def _numeric(values: dict) -> dict:
    out = {}
    for key, value in values.items():
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            out[key] = value
    return out


def discover_points(sweep_dir) -> list[dict]:
    """The points of a sweep folder, sorted by their parameters.

    A point is a subfolder with a results file; its parameters come from the first source that
    has them (see the package docstring).

    Parameters
    ----------
    sweep_dir : str or os.PathLike
        The sweep folder.

    Returns
    -------
    list of dict
        ``{"dir": Path, "parameters": {name: value}, "metrics": dict or None}`` per point.
    """
    sweep = Path(sweep_dir)
    summary = _summary_parameters(sweep)
    points = []
    for folder in sorted(p for p in sweep.iterdir() if results_file(p) is not None):
        metrics = _read_json(folder / "metrics.json")
        parameters = _read_json(folder / "parameters.json")
        if not isinstance(parameters, dict) or not parameters:
            parameters = metrics.get("parameters") if isinstance(metrics, dict) else None
        if not isinstance(parameters, dict) or not parameters:
            parameters = summary.get(folder.name)
        if not parameters:
            parameters = dict(re.findall(r"([A-Za-z][\w.]*)=([-+0-9.eE]+)", folder.name))
        points.append({"dir": folder, "parameters": _numeric(parameters or {}),
                       "metrics": metrics if isinstance(metrics, dict) else None})
    points.sort(key=lambda p: tuple((k, v if isinstance(v, float) else math.inf)
                                    for k, v in sorted(p["parameters"].items())))
    return points


def varied_parameters(points: list[dict]) -> list[str]:
    """The numeric parameters that take more than one value, seeds excluded, in name order.

    Parameters
    ----------
    points : list of dict
        Points as ``discover_points`` returns them.

    Returns
    -------
    list of str
        The parameter names.
    """
    names = sorted({k for p in points for k, v in p["parameters"].items() if isinstance(v, float)})
    return [k for k in names if "seed" not in k.lower()
            and len({p["parameters"].get(k) for p in points}) > 1]


def _short(name: str) -> str:
    return name.split(".", 1)[-1]


SWEEP_QUANTITIES = {
    "position": ("||p~|| [m]", lambda r: norm(*position_error(r))),
    "orientation": ("||η~|| [rad]", orientation_error_norm),
    "x": ("slow ||x|| [-]", lambda r: r["controller.x_norm"]),
    "z": ("medium ||z|| [-]", lambda r: r["controller.z_norm"]),
    "y": ("fast ||y|| [-]", lambda r: r["controller.y_norm"]),
}


_SWEEP_COLUMNS = (["controller.ex", "controller.ey", "controller.ez", "controller.x_norm", "controller.z_norm",
                   "controller.y_norm", "controller.phi_d", "controller.theta_d", "trajectory.psi_d"]
                  + [f"plant.{s}" for s in ("x", "y", "z", "phi", "theta", "psi")]
                  + [f"trajectory.{a}_d" for a in "xyz"] + ["sensor.x"])


def moving_rms(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Root of the mean of y² over the trailing ``window`` seconds at every sample.

    Fewer samples enter at the start; non-finite samples count as zero.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times, increasing, s.
    y : numpy.ndarray
        Values at ``t``.
    window : float
        Length of the trailing window, s.

    Returns
    -------
    numpy.ndarray
        The moving RMS, one value per sample.
    """
    y2 = np.where(np.isfinite(y), np.asarray(y, float) ** 2, 0.0)
    csum = np.concatenate([[0.0], np.cumsum(y2)])
    first = np.searchsorted(t, t - window + 1e-12, side="left")
    count = np.arange(1, t.size + 1) - first
    return np.sqrt((csum[1:] - csum[first]) / np.maximum(count, 1))


def figure_sweep_overlay(runs: list[tuple[dict, object]], quantities: list[str], colour_by: list[str],
                         title: str = "", log: bool = True, smooth: float | None = None) -> Figure:
    """Overlay of quantities over time for every sweep point, as the paper's Figs. 4-6.

    Rows are quantities; columns are the parameters that set the colour, one colour per value
    with a legend. A point lacking a quantity's columns is left out of that panel.

    Parameters
    ----------
    runs : list of tuple
        ``(parameters, results)`` per point.
    quantities : list of str
        Keys of ``SWEEP_QUANTITIES``.
    colour_by : list of str
        Parameter names, one figure column each (empty: one column, one colour).
    title : str, optional
        The figure's title.
    log : bool, optional
        Logarithmic value axes (default True).
    smooth : float, optional
        Draw the moving RMS over this window, s, instead of the raw signal (for noisy runs,
        where the raw curves of a grid cover each other).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).
    """
    columns = colour_by or [None]
    fig = Figure(figsize=(6.5 * len(columns), 2.8 * len(quantities)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(quantities), len(columns), sharex=True, squeeze=False))
    for j, parameter in enumerate(columns):
        values = sorted({p.get(parameter) for p, _ in runs}) if parameter else [None]
        cmap = colormaps["viridis"]
        colour = {v: cmap(0.0 if len(values) == 1 else k / (len(values) - 1) * 0.9) for k, v in enumerate(values)}
        for i, quantity in enumerate(quantities):
            ax = axes[i, j]
            label, extract = SWEEP_QUANTITIES[quantity]
            for parameters, res in runs:
                try:
                    y = extract(res)
                except KeyError:
                    continue
                if smooth:
                    y = moving_rms(res.time, y, smooth)
                plot_line(ax, res.time, y, log=log, lw=0.9, color=colour[parameters.get(parameter)] if parameter
                      else None)
            if log:
                ax.set_yscale("log")
            ax.set_ylabel(label if not smooth else f"{label}, {smooth:g} s moving RMS")
            ax.grid(alpha=0.3, which="both")
        if parameter:
            handles = [Line2D([], [], color=colour[v], label=f"{_short(parameter)} = {v:g}") for v in values]
            axes[0, j].legend(handles=handles, loc="upper right", fontsize=8,
                              title=f"colour: {_short(parameter)}")
            axes[0, j].set_title(f"coloured by {parameter}", fontsize=9)
        axes[-1, j].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def figure_heatmap(matrix, row_labels, col_labels, title: str, *, row_name: str = "", col_name: str = "",
                   value_label: str = "", cell_format: str = "{:.3g}", cmap: str = "viridis") -> Figure:
    """Heat map of a matrix of values, each cell labelled with its value.

    Parameters
    ----------
    matrix : sequence of sequences of float or None
        Rows x columns; None or NaN cells are grey and printed as "–".
    row_labels, col_labels : sequence
        Tick labels of the rows and the columns.
    title : str
        The axes' title.
    row_name, col_name : str, optional
        Axis labels.
    value_label : str, optional
        Label of the colour bar.
    cell_format : str, optional
        Format of the cell texts (default ``"{:.3g}"``).
    cmap : str, optional
        Matplotlib colour map name (default viridis).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).
    """
    values = np.array([[np.nan if v is None else float(v) for v in row] for row in matrix], float)
    fig = Figure(figsize=(1.2 * values.shape[1] + 3.0, 0.7 * values.shape[0] + 2.0), layout="constrained")
    ax = fig.subplots()
    colours = colormaps[cmap].with_extremes(bad="0.8")
    image = ax.imshow(np.ma.masked_invalid(values), cmap=colours, aspect="auto", origin="lower")
    ax.set_xticks(range(values.shape[1]), [str(c) for c in col_labels])
    ax.set_yticks(range(values.shape[0]), [str(r) for r in row_labels])
    ax.set_xlabel(col_name)
    ax.set_ylabel(row_name)
    finite = values[np.isfinite(values)]
    middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    for i in range(values.shape[0]):
        for j in range(values.shape[1]):
            v = values[i, j]
            text = "–" if not np.isfinite(v) else cell_format.format(v)
            ax.text(j, i, text, ha="center", va="center", fontsize=8,
                    color="k" if not np.isfinite(v) or v > middle else "w")
    bar = fig.colorbar(image, ax=ax)
    bar.set_label(value_label)
    ax.set_title(title)
    return fig


def plot_heatmap(matrix, row_labels, col_labels, title: str, path, **options) -> Path:
    """Write ``figure_heatmap(matrix, row_labels, col_labels, title, **options)`` to a file.

    Parameters
    ----------
    matrix : sequence of sequences of float or None
        Rows x columns (see ``figure_heatmap``).
    row_labels, col_labels : sequence
        Tick labels of the rows and the columns.
    title : str
        The axes' title.
    path : str or os.PathLike
        The file; the format from its suffix (.png, .svg or .pdf).
    **options
        Passed on to ``figure_heatmap``.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        The suffix is not a figure format.
    """
    path = Path(path)
    check_format(path.suffix or ".png")
    return save_figure(figure_heatmap(matrix, row_labels, col_labels, title, **options), path)


GRID_QUANTITIES = ("position", "orientation", "x", "z", "y")


def figure_sweep_grid(runs: list[tuple[dict, object, dict]], rows: str, cols: str, window: tuple[float, float],
                      title: str = "") -> Figure:
    """The RMS over a window of five quantities across a two-parameter grid (practical sweeps, Figs. 9-11).

    The RMS over ``window`` of ||p~||, ||η~||, ||x||, ||z||, ||y|| against ``cols`` (x axis), one
    line per value of ``rows``. A run that ended before the window's end (a breakdown) is an "x"
    on the lower edge, labelled with the time it ended.

    Parameters
    ----------
    runs : list of tuple
        ``(parameters, results, metrics)`` per point.
    rows : str
        The parameter that sets the line (and colour).
    cols : str
        The parameter on the x axis.
    window : tuple of float
        ``(t0, t1)``, s.
    title : str, optional
        The figure's title (default: names the window).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).
    """
    r_values = sorted({p[rows] for p, _, _ in runs})
    cmap = colormaps["viridis"]
    colour = {v: cmap(0.0 if len(r_values) == 1 else k / (len(r_values) - 1) * 0.9) for k, v in enumerate(r_values)}
    fig = Figure(figsize=(16, 4.2), layout="constrained")
    axes = fig.subplots(1, len(GRID_QUANTITIES))
    a, b = window
    for ax, quantity in zip(axes, GRID_QUANTITIES):
        label, extract = SWEEP_QUANTITIES[quantity]
        broken = []
        for r in r_values:
            xs, ys = [], []
            for parameters, res, metrics in sorted((x for x in runs if x[0][rows] == r), key=lambda x: x[0][cols]):
                t_end = float(res.time[-1]) if res.time.size else 0.0
                if t_end < b - 1e-6:
                    broken.append((parameters[cols], r, t_end))
                    continue
                try:
                    y = extract(res)
                except KeyError:
                    continue
                inside = (res.time >= a - 1e-9) & (res.time <= b + 1e-9) & np.isfinite(y)
                if inside.any():
                    xs.append(parameters[cols])
                    ys.append(float(np.sqrt(np.mean(y[inside] ** 2))))
            ax.plot(xs, ys, "o-", color=colour[r], lw=1.2, ms=4, label=f"{_short(rows)} = {r:g}")
        ax.set_yscale("log")
        # breakdowns: one row of markers per value of ``rows`` along the bottom (axes coordinates)
        strip = ax.get_xaxis_transform()
        for x, r, t_end in broken:
            height = 0.04 + 0.07 * r_values.index(r)
            ax.plot([x], [height], "x", color=colour[r], ms=7, mew=2, transform=strip)
            if quantity == GRID_QUANTITIES[0]:
                ax.annotate(f"{t_end:.2g} s", (x, height), xycoords=strip, textcoords="offset points",
                            xytext=(5, -3), fontsize=6, color=colour[r])
        low, high = ax.get_ylim()
        ax.set_ylim(low / (high / low) ** 0.45, high)      # room for the breakdown rows
        ax.set_xlabel(cols)
        ax.set_title(f"RMS of {label}", fontsize=9)
        ax.grid(alpha=0.3, which="both")
    handles = [Line2D([], [], color=colour[v], marker="o", label=f"{_short(rows)} = {v:g}") for v in r_values]
    handles.append(Line2D([], [], color="k", marker="x", ls="", label="broke down (time it ended)"))
    axes[0].legend(handles=handles, fontsize=7, loc="upper left")
    fig.suptitle(title or f"RMS over [{a:g}, {b:g}] s across the grid")
    return fig


def _metric_grid(points, rows: str, cols: str, key: str):
    r_values = sorted({p["parameters"][rows] for p in points})
    c_values = sorted({p["parameters"][cols] for p in points})
    cells: dict = {}
    for p in points:
        value = (p["metrics"] or {}).get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            cells.setdefault((p["parameters"][rows], p["parameters"][cols]), []).append(float(value))
    matrix = [[float(np.mean(cells[(r, c)])) if (r, c) in cells else None for c in c_values] for r in r_values]
    repeats = max((len(v) for v in cells.values()), default=0)
    return matrix, r_values, c_values, repeats


def sweep_parts(sweep_dir) -> list[Path]:
    """The folders ``plot_sweep`` draws a sweep as: itself, or its subfolders of points.

    Parameters
    ----------
    sweep_dir : str or os.PathLike
        The sweep folder.

    Returns
    -------
    list of pathlib.Path
        ``[sweep_dir]`` when its points are its own subfolders; else, sorted, the subfolders whose
        own subfolders hold results (a sweep whose points sit one level deeper).
    """
    sweep = Path(sweep_dir)
    if discover_points(sweep):
        return [sweep]
    return [sub for sub in sorted(p for p in sweep.iterdir() if p.is_dir() and p.name != "figures")
            if any(results_file(p) is not None for p in sub.iterdir() if p.is_dir())]


def plot_sweep(sweep_dir, fmt: str = "png") -> list[Path]:
    """Draw a sweep's overlay figures and metric heat maps into ``sweep_dir/figures/``.

    See the package docstring for the folder layout; a sweep whose points sit one level deeper
    is drawn per subfolder.

    Parameters
    ----------
    sweep_dir : str or os.PathLike
        The sweep folder.
    fmt : str, optional
        ``png`` (default), ``svg`` or ``pdf``.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    ValueError
        ``fmt`` is not a figure format.
    """
    fmt = check_format(fmt)
    sweep = Path(sweep_dir)
    points = discover_points(sweep)
    if not points:
        return [path for sub in sweep_parts(sweep) if sub != sweep for path in plot_sweep(sub, fmt)]
    name = scenario_name(sweep)
    colour_by = varied_parameters(points)[:2]
    runs = [(p["parameters"], read_results(p["dir"], _SWEEP_COLUMNS)) for p in points]
    out = sweep / "figures"
    practical = any(is_practical(res) for _, res in runs)
    smooth = PRACTICAL_SMOOTHING if practical else None
    figs = "Figs. 9-10" if practical else "Fig. 4"
    written = [
        save_figure(figure_sweep_overlay(runs, ["position", "orientation"], colour_by,
                                   f"{name}: position and orientation errors across the grid ({figs})",
                                   smooth=smooth),
              out / f"sweep_errors.{fmt}"),
        save_figure(figure_sweep_overlay(runs, ["x", "z", "y"], colour_by,
                                   f"{name}: slow, medium and fast state norms across the grid "
                                   f"({'Fig. 10' if practical else 'Figs. 5-6'})", smooth=smooth),
              out / f"sweep_time_scales.{fmt}"),
    ]
    grid = len(colour_by) == 2 and all(all(k in p["parameters"] for k in colour_by) for p in points)
    if grid and practical:
        rows, cols = colour_by
        stop = max(float(res.time[-1]) for _, res in runs if res.time.size)
        window = next((tuple(p["metrics"]["rms_window"]) for p in points
                       if p["metrics"] and p["metrics"].get("rms_window") and p["metrics"].get("completed")),
                      (min(50.0, stop / 3.0), stop))
        grid_runs = [(par, res, p["metrics"] or {}) for (par, res), p in zip(runs, points)]
        written.append(save_figure(figure_sweep_grid(grid_runs, rows, cols, window,
                                               f"{name}: RMS over [{window[0]:g}, {window[1]:g}] s across the "
                                               f"grid (x: broke down)"), out / f"sweep_grid_rms.{fmt}"))
    if grid:
        rows, cols = colour_by
        for key, label in HEATMAP_METRICS.items():
            matrix, r_values, c_values, repeats = _metric_grid(points, rows, cols, key)
            if repeats == 0:
                continue
            mean = f" (mean over {repeats} runs per cell)" if repeats > 1 else ""
            written.append(plot_heatmap(matrix, [f"{v:g}" for v in r_values], [f"{v:g}" for v in c_values],
                                        f"{name}: {label}{mean}", out / f"heatmap_{key}.{fmt}",
                                        row_name=rows, col_name=cols, value_label=label))
    return written


