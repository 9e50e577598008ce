"""The figures of one run (the paper's Figs. 3-7, and 9 and 11 for practical runs) and ``plot_run``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadmodel.parameters import GRAVITY, MASS

from .wiring import force_options, read_metrics
from .common import (FORCE_STAGES, as_results, check_format, instance_names, is_practical, norm, plot_line,
                     position_error, read_results, save_figure, scenario_name, stride)

__all__ = ["figure_path", "figure_errors", "figure_fast_states", "figure_time_scales", "figure_thrust_torques",
           "figure_practical_path", "FORCE_VIEW_MARGIN", "ZOOM_SECONDS", "figure_rotor_forces",
           "figure_rotor_forces_zoom", "RUN_FIGURES", "plot_run"]


#: the first seconds of a long run get a panel of their own (figs. 4 and 7): runs longer than
#: TRANSIENT_RUN seconds show [start, start + TRANSIENT_SECONDS] beside the whole run
TRANSIENT_SECONDS = 10.0
TRANSIENT_RUN = 3 * TRANSIENT_SECONDS
#: a legend beside its axes (on the right, outside), never on the curves
OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)


def _transient(res) -> float | None:
    """The end of the transient panel, s (None: the run is short enough to show whole)."""
    t = res.time
    if not len(t) or t[-1] - t[0] <= TRANSIENT_RUN:
        return None
    return float(t[0] + TRANSIENT_SECONDS)


def _tidy_3d(ax) -> None:
    """Fewer, smaller tick labels on a 3-D axes, so that they do not run into each other."""
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.tick_params(labelsize=7, pad=1)


def _paths_3d(ax, res) -> None:
    """Flown path below, desired path on top (drawn last, thicker), both starts marked."""
    s = stride(res.time.size)
    ax.plot(res["plant.x"][s], res["plant.y"][s], res["plant.z"][s], color="tab:blue", lw=0.8, label="flown p")
    ax.plot(res["trajectory.x_d"][s], res["trajectory.y_d"][s], res["trajectory.z_d"][s], "--",
            color="tab:red", lw=1.4, label="desired p_d (on top)")
    ax.scatter([res["plant.x"][0]], [res["plant.y"][0]], [res["plant.z"][0]], color="k", marker="o", s=30,
               depthshade=False, label=f"start of p, t = {res.time[0]:g} s")
    ax.scatter([res["trajectory.x_d"][0]], [res["trajectory.y_d"][0]], [res["trajectory.z_d"][0]], color="tab:red",
               marker="^", s=40, depthshade=False, label="start of p_d")
    ax.set_xlabel("x [m]", fontsize=8)
    ax.set_ylabel("y [m]", fontsize=8)
    ax.set_zlabel("z [m]", fontsize=8)
    _tidy_3d(ax)


def figure_path(res, title: str = "") -> Figure:
    """Fig. 3: 3-D path of the quadrotor and the desired path on top of it, both starts marked.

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
    fig = Figure(figsize=(7.5, 6), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    _paths_3d(ax, res)
    ax.set_title(f"{title}: 3-D path (Fig. 3)" if title else "3-D path (Fig. 3)")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8)
    return fig


def figure_errors(res, title: str = "") -> Figure:
    """Fig. 4-like: position, velocity, integral (when derivable) and orientation errors.

    A run longer than ``TRANSIENT_RUN`` gets two columns: the components over the first
    ``TRANSIENT_SECONDS`` (the transient) and the norms over the whole run on a log axis (the
    decay and the error left in steady state).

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
    quantities = [(ep, ("x~", "y~", "z~"), "||p~||", "m", "position error p~ = p_d - p"),
                  (ev, ("vx~", "vy~", "vz~"), "||p~'||", "m/s", "velocity error p~' = p_d' - p'")]
    if integral is not None:
        quantities.append(([integral], ("||ξ||",), "||ξ||", "rad",
                           "integral of the angular-rate error ξ, from ||x||² - ||p~||² - ||p~'||²"))
    quantities.append((eta, ("φ~", "θ~", "ψ~"), "||η~||", "rad", "orientation error η~ = η_d - η"))
    end = _transient(res)
    columns = 1 if end is None else 2
    fig = Figure(figsize=(8 if columns == 1 else 13, 2.4 * len(quantities)), layout="constrained")
    axes = np.array(fig.subplots(len(quantities), columns, sharex="col", squeeze=False))
    first = t <= end if end is not None else slice(None)
    for row, (parts, names, norm_name, unit, what) in enumerate(quantities):
        ax = axes[row, 0]
        for k, (part, name) in enumerate(zip(parts, names)):
            plot_line(ax, t[first], part[first], lw=1.0, color="tab:purple" if len(parts) == 1 else f"C{k}", label=name)
        ax.set_ylabel(f"[{unit}]")
        ax.set_title(what + (f", first {TRANSIENT_SECONDS:g} s" if end is not None else ""), fontsize=9)
        ax.legend(**OUTSIDE)
        ax.grid(alpha=0.3)
        if end is not None:
            ax = axes[row, 1]
            values = norm(*parts)
            plot_line(ax, t, values, log=True, lw=1.0, color="k", label=norm_name)
            ax.set_yscale("log")
            # the view of the run after its first 1 %: a start exactly on the trajectory (||p~(0)|| of
            # 1e-16) would squeeze the rest into the top of the axis
            later = values[(t > t[0] + 0.01 * (t[-1] - t[0])) & np.isfinite(values) & (values > 0)]
            if later.size:
                ax.set_ylim(bottom=0.5 * float(later.min()))
            ax.set_ylabel(f"{norm_name} [{unit}] (log)")
            ax.set_title(f"{norm_name}, whole run", fontsize=9)
            ax.legend(**OUTSIDE)
            ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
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
        ax.legend(**OUTSIDE)
        ax.grid(alpha=0.3)
    zoomed = zoom is not None and not is_practical(res) and t[-1] > zoom
    if zoomed:
        axes[-1].set_xlim(t[0], zoom)
    axes[-1].set_xlabel("time [s]")
    suffix = f", first {zoom:g} s" if zoomed else ""
    fig.suptitle(f"{title}: fast states (Fig. 5{suffix})" if title else f"fast states (Fig. 5{suffix})")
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
    ax.legend(**OUTSIDE)
    ax.grid(alpha=0.3, which="both")
    which = "Fig. 10" if is_practical(res) else "Fig. 6"
    ax.set_title(f"{title}: time-scale state norms ({which})" if title else f"time-scale state norms ({which})")
    return fig


def figure_thrust_torques(res, title: str = "", stages=None, hover: float = MASS * GRAVITY / 4.0) -> Figure:
    """Fig. 7: total thrust T = f1 + ... + f4 (eq. (5)) and the commanded torques μ_r.

    The thrust is drawn at every stage of the force chain that is recorded (``stages``, the
    saturated stage left out). A run longer than ``TRANSIENT_RUN`` gets two columns: the first
    ``TRANSIENT_SECONDS`` and the whole run, the latter's view set by the values after the
    transient (the spike at t = 0 is cut, the title says so).

    Parameters
    ----------
    res : Results
        Recorded results of one run (or anything with ``.time``, ``.columns``, ``[column]``, ``in``).
    title : str, optional
        Scenario name put in front of the figure's title.
    stages : list of (str, str), optional
        ``(instance, label)`` of the force stages (``wiring.force_chain``); default
        ``FORCE_STAGES``, the shipped Fig. 8 chain.
    hover : float, optional
        The hover force per rotor, N; the thrust ``4 hover = m g`` is drawn.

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
    end = _transient(res)
    columns = 1 if end is None else 2
    fig = Figure(figsize=(8.5 if columns == 1 else 13, 5.5), layout="constrained")
    axes = np.array(fig.subplots(2, columns, sharex="col", squeeze=False))
    shown = [(instance, label) for instance, label in (stages or FORCE_STAGES)
             if not label.startswith("saturated") and all(f"{instance}.f{k}" in res for k in range(1, 5))]
    thrusts = [(sum(res[f"{instance}.f{j}"] for j in range(1, 5)), instance, label) for instance, label in shown]
    torques = [(res[f"controller.tau_{axis}"], f"τ_{axis}") for axis in ("x", "y", "z")]
    for col in range(columns):
        sel = (t <= end) if col == 0 and end is not None else slice(None)
        ax_t, ax_tau = axes[0, col], axes[1, col]
        for k, (thrust, instance, label) in enumerate(thrusts):
            plot_line(ax_t, t[sel], thrust[sel], lw=1.0, color=f"C{k}",
                      alpha=0.6 if instance == "controller" and len(shown) > 1 else 1.0, label=f"T, {label}")
        ax_t.axhline(4 * hover, color="k", ls=":", lw=0.8, label=f"m g = {4 * hover:.4g} N")
        for thrust_or_torque in (torques,):
            for k, (tau, label) in enumerate(thrust_or_torque):
                plot_line(ax_tau, t[sel], tau[sel], lw=1.0, color=f"C{k}", label=label)
        span = "whole run" if col == 1 or end is None else f"first {TRANSIENT_SECONDS:g} s"
        ax_t.set_title(f"thrust, {span}", fontsize=9)
        ax_tau.set_title(f"commanded torques μ_r = τ_a, {span}", fontsize=9)
        if col == 1:       # the view of the values after the transient
            after = t > end
            for ax, values, extra in ((ax_t, [v for v, _, _ in thrusts], [4 * hover]),
                                      (ax_tau, [v for v, _ in torques], [])):
                finite = np.concatenate([v[after][np.isfinite(v[after])] for v in values] + [np.array(extra)])
                if finite.size:
                    low, high = float(finite.min()), float(finite.max())
                    pad = 0.1 * (high - low) or 0.05 * max(abs(high), 1e-6)
                    ax.set_ylim(low - pad, high + pad)
            ax_t.set_title(f"thrust, whole run (view of t > {end:g} s; the transient is cut)", fontsize=9)
            ax_tau.set_title("commanded torques, whole run (view of t > "
                             f"{end:g} s)", fontsize=9)
        ax_t.set_ylabel("thrust T [N]")
        ax_tau.set_ylabel("torque [N m]")
        ax_tau.set_xlabel("time [s]")
        for ax in (ax_t, ax_tau):
            ax.legend(**OUTSIDE)
            ax.grid(alpha=0.3)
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
    fig = Figure(figsize=(13, 5.5), layout="constrained")
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    _paths_3d(ax3, res)
    ax3.legend(loc="upper left", bbox_to_anchor=(-0.05, 1.0), fontsize=7)
    ax3.set_title("path", fontsize=9)
    ax = fig.add_subplot(1, 2, 2)
    if all(f"sensor.v{a}" in res for a in "xyz"):
        plot_line(ax, t, norm(*(res[f"sensor.v{a}"] for a in "xyz")), color="0.7", lw=0.5, label="measured ||p'_m||")
    plot_line(ax, t, norm(*(res[f"plant.v{a}"] for a in "xyz")), color="tab:blue", lw=1.0, label="flown ||p'||")
    plot_line(ax, t, norm(*(res[f"trajectory.v{a}_d"] for a in "xyz")), "--", color="tab:red", lw=1.0,
              label="desired ||p_d'||")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [m/s]")
    ax.legend(**OUTSIDE)
    ax.grid(alpha=0.3)
    ax.set_title("speed norms", fontsize=9)
    fig.suptitle(f"{title}: flown vs desired path (Fig. 9)" if title else "flown vs desired path (Fig. 9)")
    return fig


FORCE_VIEW_MARGIN = 0.5     # view of the force panels: [f_min, f_max] widened by this fraction each side


ZOOM_SECONDS = 5.0          # length of the zoomed rotor-force figure [s]



def figure_rotor_forces(res, title: str = "", f_min: float | None = 0.0, f_max: float | None = 1.0,
                        hover: float = MASS * GRAVITY / 4.0, window: tuple[float, float] | None = None,
                        stages=None) -> Figure:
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
    f_min, f_max : float or None, optional
        The saturation limits drawn, N (default 0 and 1); None: the run has no saturation, no
        limits are drawn.
    hover : float, optional
        The hover force per rotor drawn, N (default m g / 4 of the default plant).
    window : tuple of float, optional
        ``(t0, t1)``, s: draw only that interval (a zoom). Default: all.
    stages : list of (str, str), optional
        ``(instance, label)`` of the force stages (``wiring.force_chain``); default
        ``FORCE_STAGES``, the shipped Fig. 8 chain. A stage whose forces were not recorded is
        left out.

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
    stages = [(i, label) for i, label in (stages or FORCE_STAGES) if all(f"{i}.f{k}" in res for k in range(1, 5))]
    if not stages:
        raise KeyError("no rotor forces recorded")
    limited = f_min is not None and f_max is not None
    if limited:
        band = f_max - f_min if math.isfinite(f_max - f_min) and f_max > f_min else 1.0
        view = (f_min - FORCE_VIEW_MARGIN * band, f_max + FORCE_VIEW_MARGIN * band)
    else:
        view = (-math.inf, math.inf)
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
        if limited:
            ax.axhline(f_min, color="tab:red", ls=":", lw=1.0, label=f"limits [{f_min:g}, {f_max:g}] N")
            ax.axhline(f_max, color="tab:red", ls=":", lw=1.0)
        name = f"rotor {k}"
        if lowest < view[0] or highest > view[1]:
            ax.set_ylim(*view)
            name += f" (commanded range [{lowest:.3g}, {highest:.3g}] N, cut by the view)"
        ax.set_ylabel(f"f{k} [N]")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=4, fontsize=8)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    span = f", t in [{window[0]:g}, {window[1]:g}] s" if window is not None else ""
    fig.suptitle(f"{title}: rotor forces (Fig. 11{span})" if title else f"rotor forces (Fig. 11{span})")
    return fig


def figure_rotor_forces_zoom(res, title: str = "", seconds: float = ZOOM_SECONDS, **options) -> Figure | None:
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
    **options
        ``f_min``, ``f_max``, ``hover``, ``stages`` of ``figure_rotor_forces``.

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
    return figure_rotor_forces(res, title, window=(start, start + seconds), **options)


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
    wired = force_options(read_metrics(folder), res)
    written = []
    for stem, builder, practical_only in RUN_FIGURES:
        if practical_only and not practical:
            continue
        try:
            fig = builder(res, name, **wired.get(builder.__name__, {}))
        except KeyError:
            continue        # the run lacks that figure's columns (e.g. no trajectory recorded)
        if fig is None:     # not meaningful for this run (e.g. a zoom of a short run)
            continue
        written.append(save_figure(fig, folder / "figures" / f"{stem}.{fmt}"))
    return written


