"""Figures of a run and of a sweep, like the paper's Figs. 3-7 and 9-11 (matplotlib).

Figures are built on ``matplotlib.figure.Figure`` objects (rendered by the Agg canvas for
PNG; no pyplot, no global state), so worker processes and tests can draw in parallel. Every
``figure_*`` builder returns its Figure for inspection; ``plot_run``, ``plot_sweep`` and
``plot_heatmap`` write files and return their paths. ``fmt`` is ``png`` (default), ``svg`` or
``pdf``. Lines with more than 20 000 points are decimated by a min/max envelope per bin, which
keeps every spike and extreme (3-D paths are thinned by stride).

Run folder (read by ``plot_run``), as the interface spec says::

    <run>/results.csv      "time" then "<instance>.<variable>" columns (header line, comma separated),
                           or results.parquet with the same columns (orchestrator.store)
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
"""
from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib import colormaps

from quadmodel.parameters import GRAVITY, MASS

from .store import results_file

FORMATS = ("png", "svg", "pdf")
MAX_POINTS = 20_000
FORCE_STAGES = (("controller", "commanded (controller)"), ("saturation", "saturated"),
                ("lag", "actuator (lag)"), ("wind", "with wind (plant input)"), ("plant", "plant input"))
PRACTICAL_INSTANCES = ("saturation", "lag", "wind", "sensor")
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


class Results:
    """Columns of a results.csv in memory: ``.time``, ``.columns``, ``[column]`` (KeyError if absent)."""

    def __init__(self, columns: list[str], data: np.ndarray, source: Path | None = None):
        self.columns = list(columns[1:])
        self._index = {name: k + 1 for k, name in enumerate(self.columns)}
        self.data = data
        self.time = data[:, 0]
        self.source = source

    def __getitem__(self, column: str) -> np.ndarray:
        return self.data[:, self._index[column]]

    def __contains__(self, column: str) -> bool:
        return column in self._index

    def instances(self) -> set[str]:
        return {c.split(".", 1)[0] for c in self.columns}


def read_results(path, columns=None) -> Results:
    """Read a results.csv or results.parquet (or the one in folder ``path``); ``columns`` keeps
    only those (and time).

    Unknown names in ``columns`` are ignored (callers check with ``in``).
    """
    from .store import read_results as read_store, results_file

    path = Path(path)
    if path.is_dir():
        path = results_file(path) or path / "results.csv"
    time, names, data = read_store(path, columns)
    return Results(["time", *names], np.column_stack([time, data]), path)


# ---------------------------------------------------------------- helpers

def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Min/max envelope decimation to at most about ``max_points`` points, in time order."""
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


def _stride(n: int, max_points: int = MAX_POINTS) -> slice:
    return slice(None, None, max(1, int(math.ceil(n / max_points))))


def _line(ax, t, y, *args, log=False, **kwargs):
    y = np.asarray(y, float)
    if log:
        y = np.where(y > 0, y, np.nan)
    td, yd = decimate(np.asarray(t, float), y)
    return ax.plot(td, yd, *args, **kwargs)


def _norm(*parts: np.ndarray) -> np.ndarray:
    return np.sqrt(sum(p ** 2 for p in parts))


def _is_practical(res) -> bool:
    return bool(set(res.instances()) & set(PRACTICAL_INSTANCES))


def _position_error(res):
    """p~ components [m]: true error when a sensor is in the loop, else the controller's."""
    true = all(f"plant.{a}" in res and f"trajectory.{a}_d" in res for a in "xyz")
    if all(f"controller.e{a}" in res for a in "xyz") and not ("sensor" in res.instances() and true):
        return [res[f"controller.e{a}"] for a in "xyz"]
    return [res[f"trajectory.{a}_d"] - res[f"plant.{a}"] for a in "xyz"]


def _orientation_error_norm(res):
    """||η~|| [rad]: true (η_d - plant η) when a sensor is in the loop, else the controller's z_norm."""
    true = all(c in res for c in ("controller.phi_d", "controller.theta_d", "trajectory.psi_d", "plant.phi"))
    if "controller.z_norm" in res and not ("sensor" in res.instances() and true):
        return res["controller.z_norm"]
    return _norm(res["controller.phi_d"] - res["plant.phi"], res["controller.theta_d"] - res["plant.theta"],
                 res["trajectory.psi_d"] - res["plant.psi"])


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path


def _check_format(fmt: str) -> str:
    fmt = fmt.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r} is not one of {', '.join(FORMATS)}")
    return fmt


# ---------------------------------------------------------------- single run

def figure_path(res, title: str = "") -> Figure:
    """Fig. 3: 3-D path of the quadrotor against the desired path, with the start point."""
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    s = _stride(res.time.size)
    ax.plot(res["trajectory.x_d"][s], res["trajectory.y_d"][s], res["trajectory.z_d"][s], "--",
            color="tab:red", lw=1.0, label="desired p_d")
    ax.plot(res["plant.x"][s], res["plant.y"][s], res["plant.z"][s], color="tab:blue", lw=1.0, label="quadrotor p")
    ax.scatter([res["plant.x"][0]], [res["plant.y"][0]], [res["plant.z"][0]], color="k", marker="o", s=30,
               label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{title}: 3-D path (Fig. 3)" if title else "3-D path (Fig. 3)")
    ax.legend(loc="upper left")
    return fig


def figure_errors(res, title: str = "") -> Figure:
    """Fig. 4-like: position, velocity, integral (when derivable) and orientation errors."""
    t = res.time
    ep = _position_error(res)
    ev = [res[f"trajectory.v{a}_d"] - res[f"plant.v{a}"] for a in "xyz"]
    eta = [res["controller.phi_d"] - res["plant.phi"], res["controller.theta_d"] - res["plant.theta"],
           res["trajectory.psi_d"] - res["plant.psi"]]
    # ||xi||^2 = ||x||^2 - ||p~||^2 - ||p~'||^2 (x = [p~; p~'; xi], §8); meaningless with sensor noise
    integral = None
    if "controller.x_norm" in res and "sensor" not in res.instances():
        squared = res["controller.x_norm"] ** 2 - sum(e ** 2 for e in ep) - sum(e ** 2 for e in ev)
        integral = np.sqrt(np.clip(squared, 0.0, None))
    rows = 4 if integral is not None else 3
    fig = Figure(figsize=(8, 2.4 * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True)
    for ax, parts, names, unit, what in (
            (axes[0], ep, ("x~", "y~", "z~"), "m", "position error p~ = p_d - p"),
            (axes[1], ev, ("vx~", "vy~", "vz~"), "m/s", "velocity error p~' = p_d' - p'"),
            (axes[-1], eta, ("φ~", "θ~", "ψ~"), "rad", "orientation error η~ = η_d - η")):
        for part, name in zip(parts, names):
            _line(ax, t, part, lw=1.0, label=name)
        ax.set_ylabel(f"{what.split(' = ')[0].split()[0]} error [{unit}]")
        ax.set_title(what, fontsize=9)
        ax.legend(loc="upper right", ncol=3, fontsize=8)
        ax.grid(alpha=0.3)
    if integral is not None:
        _line(axes[2], t, integral, color="tab:purple", lw=1.0, label="||ξ||")
        axes[2].set_ylabel("integral error [rad]")
        axes[2].set_title("integral of the angular-rate error ξ, from ||x||² - ||p~||² - ||p~'||²", fontsize=9)
        axes[2].legend(loc="upper right", fontsize=8)
        axes[2].grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}: tracking errors (Fig. 4)" if title else "tracking errors (Fig. 4)")
    return fig


def figure_fast_states(res, title: str = "", zoom: float | None = 10.0) -> Figure:
    """Fig. 5: norms of the fast states y1, y2, y3 (§8). Ideal runs are zoomed on [0, zoom] s."""
    t = res.time
    fig = Figure(figsize=(8, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, k, what in zip(axes, (1, 2, 3), ("ω~ + K_pw⁻¹K_iw ξ", "ν_p1 + K_pp p~ + K_dp p~'",
                                            "ν_p2 + K_pp p~ + K_dp p~'")):
        _line(ax, t, res[f"controller.y{k}_norm"], lw=1.0, color=f"C{k - 1}", label=f"||y{k}||")
        ax.set_ylabel(f"||y{k}|| [-]")
        ax.set_title(f"y{k} = {what}", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    zoomed = zoom is not None and not _is_practical(res) and t[-1] > zoom
    if zoomed:
        axes[-1].set_xlim(t[0], zoom)
    axes[-1].set_xlabel("time [s]")
    suffix = f" (first {zoom:g} s)" if zoomed else ""
    fig.suptitle(f"{title}: fast states (Fig. 5){suffix}" if title else f"fast states (Fig. 5){suffix}")
    return fig


def figure_time_scales(res, title: str = "") -> Figure:
    """Fig. 6 (Fig. 10 for practical runs): norms of the slow x, medium z and fast y states."""
    t = res.time
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for name, what, colour in (("x", "slow ||x||", "tab:blue"), ("z", "medium ||z|| = ||η~||", "tab:green"),
                               ("y", "fast ||y||", "tab:red")):
        _line(ax, t, res[f"controller.{name}_norm"], log=True, lw=1.0, color=colour, label=what)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("state norm [-] (mixed units)")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3, which="both")
    which = "Fig. 10" if _is_practical(res) else "Fig. 6"
    ax.set_title(f"{title}: time-scale state norms ({which})" if title else f"time-scale state norms ({which})")
    return fig


def figure_thrust_torques(res, title: str = "") -> Figure:
    """Fig. 7: total thrust T = f1 + ... + f4 (eq. (5)) and the commanded torques μ_r."""
    t = res.time
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax_t, ax_tau = fig.subplots(2, 1, sharex=True)
    shown = [(instance, label) for instance, label in FORCE_STAGES
             if instance != "saturation" and all(f"{instance}.f{k}" in res for k in range(1, 5))]
    for k, (instance, label) in enumerate(shown):
        thrust = sum(res[f"{instance}.f{j}"] for j in range(1, 5))
        _line(ax_t, t, thrust, lw=1.0, color=f"C{k}", alpha=0.6 if instance == "controller" and len(shown) > 1
              else 1.0, label=f"T, {label}")
    ax_t.axhline(MASS * GRAVITY, color="k", ls=":", lw=0.8, label="m g")
    ax_t.set_ylabel("thrust T [N]")
    ax_t.legend(loc="upper right", fontsize=8)
    ax_t.grid(alpha=0.3)
    for axis in ("x", "y", "z"):
        _line(ax_tau, t, res[f"controller.tau_{axis}"], lw=1.0, label=f"τ_{axis}")
    ax_tau.set_ylabel("torque [N m]")
    ax_tau.set_xlabel("time [s]")
    ax_tau.set_title("commanded torques μ_r = τ_a", fontsize=9)
    ax_tau.legend(loc="upper right", ncol=3, fontsize=8)
    ax_tau.grid(alpha=0.3)
    fig.suptitle(f"{title}: thrust and torques (Fig. 7)" if title else "thrust and torques (Fig. 7)")
    return fig


def figure_practical_path(res, title: str = "") -> Figure:
    """Figs. 9-10-like: flown vs desired 3-D path, and the speed norms ||p'||, ||p_d'||."""
    t = res.time
    fig = Figure(figsize=(12, 5), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    s = _stride(t.size)
    ax3.plot(res["trajectory.x_d"][s], res["trajectory.y_d"][s], res["trajectory.z_d"][s], "--", color="tab:red",
             lw=1.0, label="desired p_d")
    ax3.plot(res["plant.x"][s], res["plant.y"][s], res["plant.z"][s], color="tab:blue", lw=0.8, label="flown p")
    ax3.scatter([res["plant.x"][0]], [res["plant.y"][0]], [res["plant.z"][0]], color="k", s=30, label="start")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title("path", fontsize=9)
    ax = fig.add_subplot(1, 2, 2)
    if all(f"sensor.v{a}" in res for a in "xyz"):
        _line(ax, t, _norm(*(res[f"sensor.v{a}"] for a in "xyz")), color="0.7", lw=0.5, label="measured ||p'_m||")
    _line(ax, t, _norm(*(res[f"plant.v{a}"] for a in "xyz")), color="tab:blue", lw=1.0, label="flown ||p'||")
    _line(ax, t, _norm(*(res[f"trajectory.v{a}_d"] for a in "xyz")), "--", color="tab:red", lw=1.0,
          label="desired ||p_d'||")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_title("speed norms", fontsize=9)
    fig.suptitle(f"{title}: flown vs desired path (Fig. 9)" if title else "flown vs desired path (Fig. 9)")
    return fig


FORCE_VIEW_MARGIN = 0.5     # view of the force panels: [f_min, f_max] widened by this fraction each side
ZOOM_SECONDS = 5.0          # length of the zoomed rotor-force figure [s]


def figure_rotor_forces(res, title: str = "", f_min: float = 0.0, f_max: float = 1.0,
                        hover: float = MASS * GRAVITY / 4.0, window: tuple[float, float] | None = None) -> Figure:
    """Fig. 11-like: the four rotor forces along the Fig. 8 chain, m g / 4 and the limits [f_min, f_max].

    ``window`` (t0, t1) [s] draws only that interval (a zoom). When the commanded forces go
    far outside the limits (hundreds of N before a breakdown) the view is held at
    [f_min, f_max] widened by FORCE_VIEW_MARGIN, so the saturated and applied forces stay
    readable; the panel title then gives the commanded range, which the view cuts.
    """
    t = res.time
    sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
    t = t[sel]
    fig = Figure(figsize=(11, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    stages = [(i, label) for i, label in FORCE_STAGES if f"{i}.f1" in res]
    band = f_max - f_min if math.isfinite(f_max - f_min) and f_max > f_min else 1.0
    view = (f_min - FORCE_VIEW_MARGIN * band, f_max + FORCE_VIEW_MARGIN * band)
    for k, ax in enumerate(axes, start=1):
        lowest, highest = math.inf, -math.inf
        for j, (instance, label) in enumerate(stages):
            y = res[f"{instance}.f{k}"][sel]
            _line(ax, t, y, lw=0.8 if instance != "controller" else 0.5,
                  color=f"C{j}", alpha=0.5 if instance == "controller" else 1.0, label=label)
            finite = y[np.isfinite(y)]
            if finite.size:
                lowest, highest = min(lowest, finite.min()), max(highest, finite.max())
        ax.axhline(hover, color="k", ls="--", lw=0.8, label=f"m g/4 = {hover:.4f} N")
        ax.axhline(f_min, color="tab:red", ls=":", lw=1.0, label=f"limits [{f_min:g}, {f_max:g}] N")
        ax.axhline(f_max, color="tab:red", ls=":", lw=1.0)
        name = f"rotor {k}"
        if lowest < view[0] or highest > view[1]:
            ax.set_ylim(*view)
            name += f" (commanded range [{lowest:.3g}, {highest:.3g}] N, cut by the view)"
        ax.set_ylabel(f"f{k} [N]")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    span = f", t in [{window[0]:g}, {window[1]:g}] s" if window is not None else ""
    fig.suptitle(f"{title}: rotor forces (Fig. 11{span})" if title else f"rotor forces (Fig. 11{span})")
    return fig


def figure_rotor_forces_zoom(res, title: str = "", seconds: float = ZOOM_SECONDS) -> Figure | None:
    """The rotor forces of ``figure_rotor_forces`` over ``seconds`` from the start of the RMS window
    (50 s, or a third of a shorter run), where the individual 10 ms sensor samples and the lag's
    response are visible; None for runs shorter than 4 * seconds."""
    t0, t1 = float(res.time[0]), float(res.time[-1])
    if t1 - t0 < 4.0 * seconds:
        return None
    start = t0 + min(50.0, (t1 - t0) / 3.0)
    return figure_rotor_forces(res, title, window=(start, start + seconds))


RUN_FIGURES = (("fig3_path", figure_path, False), ("fig4_errors", figure_errors, False),
               ("fig5_fast_states", figure_fast_states, False), ("fig6_time_scales", figure_time_scales, False),
               ("fig7_thrust_torques", figure_thrust_torques, False),
               ("fig9_path_speed", figure_practical_path, True), ("fig11_rotor_forces", figure_rotor_forces, True),
               ("fig11_rotor_forces_zoom", figure_rotor_forces_zoom, True))


def _scenario_name(folder: Path) -> str:
    for name in ("metrics.json", "summary.json"):
        try:
            data = json.loads((folder / name).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and isinstance(data.get("scenario"), str):
            return data["scenario"]
    return folder.resolve().name


def plot_run(results_dir, fmt: str = "png", *, title: str | None = None, results=None) -> list[Path]:
    """Draw the figures of one run into ``results_dir/figures/`` and return the files written.

    ``results`` (anything with ``.time``, ``.columns``, ``[column]``) skips reading results.csv;
    ``title`` defaults to metrics.json's "scenario" or the folder name. Figures whose columns
    are absent are skipped; practical figures only for runs with a practical block.
    """
    fmt = _check_format(fmt)
    folder = Path(results_dir)
    res = results if results is not None else read_results(folder)
    if not hasattr(res, "instances"):
        res = Results(["time"] + list(res.columns), np.column_stack([res.time] + [res[c] for c in res.columns]))
    name = title if title is not None else _scenario_name(folder)
    practical = _is_practical(res)
    written = []
    for stem, builder, practical_only in RUN_FIGURES:
        if practical_only and not practical:
            continue
        try:
            fig = builder(res, name)
        except KeyError:
            continue        # the run lacks that figure's columns (e.g. no trajectory recorded)
        if fig is None:     # not meaningful for this run (e.g. a zoom of a short run)
            continue
        written.append(_save(fig, folder / "figures" / f"{stem}.{fmt}"))
    return written


# ---------------------------------------------------------------- sweeps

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
    """The sweep's points: ``[{"dir": Path, "parameters": {...}, "metrics": dict | None}]``, sorted."""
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
    """Numeric parameters taking more than one value, seeds excluded (in name order)."""
    names = sorted({k for p in points for k, v in p["parameters"].items() if isinstance(v, float)})
    return [k for k in names if "seed" not in k.lower()
            and len({p["parameters"].get(k) for p in points}) > 1]


def _short(name: str) -> str:
    return name.split(".", 1)[-1]


SWEEP_QUANTITIES = {
    "position": ("||p~|| [m]", lambda r: _norm(*_position_error(r))),
    "orientation": ("||η~|| [rad]", _orientation_error_norm),
    "x": ("slow ||x|| [-]", lambda r: r["controller.x_norm"]),
    "z": ("medium ||z|| [-]", lambda r: r["controller.z_norm"]),
    "y": ("fast ||y|| [-]", lambda r: r["controller.y_norm"]),
}
_SWEEP_COLUMNS = (["controller.ex", "controller.ey", "controller.ez", "controller.x_norm", "controller.z_norm",
                   "controller.y_norm", "controller.phi_d", "controller.theta_d", "trajectory.psi_d"]
                  + [f"plant.{s}" for s in ("x", "y", "z", "phi", "theta", "psi")]
                  + [f"trajectory.{a}_d" for a in "xyz"] + ["sensor.x"])


def moving_rms(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Root of the mean of y² over the trailing ``window`` seconds at every sample (fewer samples
    at the start); non-finite samples count as zero."""
    y2 = np.where(np.isfinite(y), np.asarray(y, float) ** 2, 0.0)
    csum = np.concatenate([[0.0], np.cumsum(y2)])
    first = np.searchsorted(t, t - window + 1e-12, side="left")
    count = np.arange(1, t.size + 1) - first
    return np.sqrt((csum[1:] - csum[first]) / np.maximum(count, 1))


def figure_sweep_overlay(runs: list[tuple[dict, object]], quantities: list[str], colour_by: list[str],
                         title: str = "", log: bool = True, smooth: float | None = None) -> Figure:
    """Overlay of a quantity over time for every sweep point (rows: quantities; columns: the
    parameter that sets the colour, one colour per value with a legend), as the paper's Figs. 4-6.

    ``runs`` = [(parameters, results), ...]; ``quantities`` are keys of ``SWEEP_QUANTITIES``.
    ``smooth`` [s]: draw the moving RMS over that window instead of the raw signal (for noisy
    runs, where the raw curves of a grid cover each other).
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
                _line(ax, res.time, y, log=log, lw=0.9, color=colour[parameters.get(parameter)] if parameter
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
    """Heat map of ``matrix`` (rows x columns; None or NaN cells are grey and printed as "–")."""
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
    """Write ``figure_heatmap(matrix, row_labels, col_labels, title, **options)`` to ``path``
    (format from the suffix: .png, .svg or .pdf) and return the path."""
    path = Path(path)
    _check_format(path.suffix or ".png")
    return _save(figure_heatmap(matrix, row_labels, col_labels, title, **options), path)


GRID_QUANTITIES = ("position", "orientation", "x", "z", "y")


def figure_sweep_grid(runs: list[tuple[dict, object, dict]], rows: str, cols: str, window: tuple[float, float],
                      title: str = "") -> Figure:
    """Across the grid at a glance (practical sweeps, Figs. 9-11): the RMS over ``window`` of
    ||p~||, ||η~||, ||x||, ||z||, ||y|| against ``cols`` (x axis), one line per value of ``rows``.
    A run that ended before the window's end (a breakdown) is an "x" on the lower edge, labelled
    with the time it ended.

    ``runs`` = [(parameters, results, metrics), ...].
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


def plot_sweep(sweep_dir, fmt: str = "png") -> list[Path]:
    """Draw a sweep's overlay figures and metric heat maps into ``sweep_dir/figures/``.

    See the module docstring for the folder layout. Returns the files written.
    """
    fmt = _check_format(fmt)
    sweep = Path(sweep_dir)
    points = discover_points(sweep)
    if not points:
        written = []
        for sub in sorted(p for p in sweep.iterdir() if p.is_dir() and p.name != "figures"):
            if any(results_file(p) is not None for p in sub.iterdir() if p.is_dir()):
                written += plot_sweep(sub, fmt)
        return written
    name = _scenario_name(sweep)
    colour_by = varied_parameters(points)[:2]
    runs = [(p["parameters"], read_results(p["dir"], _SWEEP_COLUMNS)) for p in points]
    out = sweep / "figures"
    practical = any(_is_practical(res) for _, res in runs)
    smooth = PRACTICAL_SMOOTHING if practical else None
    figs = "Figs. 9-10" if practical else "Fig. 4"
    written = [
        _save(figure_sweep_overlay(runs, ["position", "orientation"], colour_by,
                                   f"{name}: position and orientation errors across the grid ({figs})",
                                   smooth=smooth),
              out / f"sweep_errors.{fmt}"),
        _save(figure_sweep_overlay(runs, ["x", "z", "y"], colour_by,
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
        written.append(_save(figure_sweep_grid(grid_runs, rows, cols, window,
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
