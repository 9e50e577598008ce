"""The figures of one run (the paper's Figs. 3-7, and 9 and 11 for practical runs) and ``plot_run``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadmodel.parameters import GRAVITY, MASS

from .common import (FORCE_STAGES, as_results, check_format, instance_names, is_practical, norm, plot_line,
                     position_error, read_results, save_figure, scenario_name, stride)

__all__ = ["figure_path", "figure_errors", "figure_fast_states", "figure_time_scales", "figure_thrust_torques",
           "figure_practical_path", "FORCE_VIEW_MARGIN", "ZOOM_SECONDS", "figure_rotor_forces",
           "figure_rotor_forces_zoom", "RUN_FIGURES", "plot_run"]


def figure_path(res, title: str = "") -> Figure:
    """Fig. 3: 3-D path of the quadrotor against the desired path, with the start point.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    s = stride(res.time.size)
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
    """Fig. 4-like: position, velocity, integral (when derivable) and orientation errors.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    t = res.time
    ep = position_error(res)
    ev = [res[f"trajectory.v{a}_d"] - res[f"plant.v{a}"] for a in "xyz"]
    eta = [res["controller.phi_d"] - res["plant.phi"], res["controller.theta_d"] - res["plant.theta"],
           res["trajectory.psi_d"] - res["plant.psi"]]
    # ||xi||^2 = ||x||^2 - ||p~||^2 - ||p~'||^2 (the slow state x = [p~; p~'; xi]); meaningless with sensor noise
    integral = None
    if "controller.x_norm" in res and "sensor" not in instance_names(res):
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
            plot_line(ax, t, part, lw=1.0, label=name)
        ax.set_ylabel(f"{what.split(' = ')[0].split()[0]} error [{unit}]")
        ax.set_title(what, fontsize=9)
        ax.legend(loc="upper right", ncol=3, fontsize=8)
        ax.grid(alpha=0.3)
    if integral is not None:
        plot_line(axes[2], t, integral, color="tab:purple", lw=1.0, label="||ξ||")
        axes[2].set_ylabel("integral error [rad]")
        axes[2].set_title("integral of the angular-rate error ξ, from ||x||² - ||p~||² - ||p~'||²", fontsize=9)
        axes[2].legend(loc="upper right", fontsize=8)
        axes[2].grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}: tracking errors (Fig. 4)" if title else "tracking errors (Fig. 4)")
    return fig


def figure_fast_states(res, title: str = "", zoom: float | None = 10.0) -> Figure:
    """Fig. 5: norms of the fast states y1, y2, y3 of the singular-perturbation form.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.
    zoom : float or None, optional
        Ideal runs longer than this are shown on [0, zoom] s (default 10; None: all).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    t = res.time
    fig = Figure(figsize=(8, 7), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, k, what in zip(axes, (1, 2, 3), ("ω~ + K_pw⁻¹K_iw ξ", "ν_p1 + K_pp p~ + K_dp p~'",
                                            "ν_p2 + K_pp p~ + K_dp p~'")):
        plot_line(ax, t, res[f"controller.y{k}_norm"], lw=1.0, color=f"C{k - 1}", label=f"||y{k}||")
        ax.set_ylabel(f"||y{k}|| [-]")
        ax.set_title(f"y{k} = {what}", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    zoomed = zoom is not None and not is_practical(res) and t[-1] > zoom
    if zoomed:
        axes[-1].set_xlim(t[0], zoom)
    axes[-1].set_xlabel("time [s]")
    suffix = f" (first {zoom:g} s)" if zoomed else ""
    fig.suptitle(f"{title}: fast states (Fig. 5){suffix}" if title else f"fast states (Fig. 5){suffix}")
    return fig


def figure_time_scales(res, title: str = "") -> Figure:
    """Fig. 6 (Fig. 10 for practical runs): norms of the slow x, medium z and fast y states.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    t = res.time
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for name, what, colour in (("x", "slow ||x||", "tab:blue"), ("z", "medium ||z|| = ||η~||", "tab:green"),
                               ("y", "fast ||y||", "tab:red")):
        plot_line(ax, t, res[f"controller.{name}_norm"], log=True, lw=1.0, color=colour, label=what)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("state norm [-] (mixed units)")
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3, which="both")
    which = "Fig. 10" if is_practical(res) else "Fig. 6"
    ax.set_title(f"{title}: time-scale state norms ({which})" if title else f"time-scale state norms ({which})")
    return fig


def figure_thrust_torques(res, title: str = "") -> Figure:
    """Fig. 7: total thrust T = f1 + ... + f4 (eq. (5)) and the commanded torques μ_r.

    The thrust is drawn at every stage of the force chain that is recorded (``FORCE_STAGES``,
    the saturated stage left out).

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    t = res.time
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax_t, ax_tau = fig.subplots(2, 1, sharex=True)
    shown = [(instance, label) for instance, label in FORCE_STAGES
             if instance != "saturation" and all(f"{instance}.f{k}" in res for k in range(1, 5))]
    for k, (instance, label) in enumerate(shown):
        thrust = sum(res[f"{instance}.f{j}"] for j in range(1, 5))
        plot_line(ax_t, t, thrust, lw=1.0, color=f"C{k}", alpha=0.6 if instance == "controller" and len(shown) > 1
              else 1.0, label=f"T, {label}")
    ax_t.axhline(MASS * GRAVITY, color="k", ls=":", lw=0.8, label="m g")
    ax_t.set_ylabel("thrust T [N]")
    ax_t.legend(loc="upper right", fontsize=8)
    ax_t.grid(alpha=0.3)
    for axis in ("x", "y", "z"):
        plot_line(ax_tau, t, res[f"controller.tau_{axis}"], lw=1.0, label=f"τ_{axis}")
    ax_tau.set_ylabel("torque [N m]")
    ax_tau.set_xlabel("time [s]")
    ax_tau.set_title("commanded torques μ_r = τ_a", fontsize=9)
    ax_tau.legend(loc="upper right", ncol=3, fontsize=8)
    ax_tau.grid(alpha=0.3)
    fig.suptitle(f"{title}: thrust and torques (Fig. 7)" if title else "thrust and torques (Fig. 7)")
    return fig


def figure_practical_path(res, title: str = "") -> Figure:
    """Figs. 9-10-like: flown vs desired 3-D path, and the speed norms ||p'||, ||p_d'||.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
    t = res.time
    fig = Figure(figsize=(12, 5), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    s = stride(t.size)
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
        plot_line(ax, t, norm(*(res[f"sensor.v{a}"] for a in "xyz")), color="0.7", lw=0.5, label="measured ||p'_m||")
    plot_line(ax, t, norm(*(res[f"plant.v{a}"] for a in "xyz")), color="tab:blue", lw=1.0, label="flown ||p'||")
    plot_line(ax, t, norm(*(res[f"trajectory.v{a}_d"] for a in "xyz")), "--", color="tab:red", lw=1.0,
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

    When the commanded forces go far outside the limits (hundreds of N before a breakdown) the
    view is held at [f_min, f_max] widened by ``FORCE_VIEW_MARGIN``, so the saturated and applied
    forces stay readable; the panel title then gives the commanded range, which the view cuts.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.
    f_min, f_max : float, optional
        The saturation limits drawn, N (default 0 and 1).
    hover : float, optional
        The hover force per rotor drawn, N (default m g / 4 of the default plant).
    window : tuple of float, optional
        ``(t0, t1)``, s: draw only that interval (a zoom). Default: all.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not yet written).

    Raises
    ------
    KeyError
        A column the figure needs is absent.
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
            plot_line(ax, t, y, lw=0.8 if instance != "controller" else 0.5,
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
    """The rotor forces of ``figure_rotor_forces`` over ``seconds`` from the start of the RMS window.

    The window starts at 50 s, or a third of a shorter run; there the individual 10 ms sensor
    samples and the lag's response are visible.

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.
    seconds : float, optional
        Length of the zoom, s (default ``ZOOM_SECONDS``).

    Returns
    -------
    matplotlib.figure.Figure or None
        The figure, or None for runs shorter than 4 * ``seconds``.

    Raises
    ------
    KeyError
        A column the figure needs is absent.
    """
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


def plot_run(results_dir, fmt: str = "png", *, title: str | None = None, results=None) -> list[Path]:
    """Draw the figures of one run into ``results_dir/figures/`` and return the files written.

    Figures whose columns are absent are skipped; the practical figures are drawn only for runs
    with an instance of the practical conditions.

    Parameters
    ----------
    results_dir : str or os.PathLike
        The run folder (results.csv or results.parquet, metrics.json).
    fmt : str, optional
        ``png`` (default), ``svg`` or ``pdf``.
    title : str, optional
        Name in the titles (default: metrics.json's "scenario", else the folder name).
    results : Results, optional
        The results in memory (anything with ``.time``, ``.columns``, ``[column]``); skips
        reading the folder's results file.

    Returns
    -------
    list of pathlib.Path
        The figure files written.

    Raises
    ------
    ValueError
        ``fmt`` is not a figure format.
    """
    fmt = check_format(fmt)
    folder = Path(results_dir)
    res = as_results(results) if results is not None else read_results(folder)
    name = title if title is not None else scenario_name(folder)
    practical = is_practical(res)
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
        written.append(save_figure(fig, folder / "figures" / f"{stem}.{fmt}"))
    return written


