"""What the paper printed, set beside the measured numbers in ``paper``'s report.

The paper prints figures, not tables of numbers: Figs. 3-7 (the ideal flight and the ε grid of
Section 5) and Figs. 9-11 (the practical flights of Section 6, bounded with the noise it
prints). The numbers here read those figures as an independent monolithic simulation of the
same equations did (docs/model.md §13: (a) the ideal flight, (b) the ε grid, (c) the practical
loop); each entry names the paper's figure it stands for and the §13 table it comes from.
``tests/test_paper_report.py`` checks that every number here is the one docs/model.md prints.

- ``IDEAL``: metric key (or ``"p_err@<t>"``, ‖p~‖ at t s) -> printed text, of the ideal flight.
- ``PRACTICAL``: ``{"rf": {...}, "helix": {...}}``, metric key -> printed text, of the
  practical flights that start on the trajectory with noise on p and η only.
- ``BREAKDOWN``: the printed noise from null initial conditions, actuator at 0 N: what the
  paper shows and when the reference broke down.
- ``GRID``: ``{(ε1, ε2): (t5, λ_y, λ_z, λ_x, t1%_y, t1%_z, t1%_x)}`` of the ε grid.
- ``CAPTIONS``: figure file stem -> what the figure shows (``caption`` adds the prefixes).
"""
from __future__ import annotations

__all__ = ["IDEAL", "IDEAL_TIMES", "PRACTICAL", "BREAKDOWN", "GRID", "GRID_COLUMNS", "CAPTIONS", "caption",
           "printed_grid_table"]

#: ‖p~‖ of the ideal flight at these times (s), as printed
IDEAL_TIMES = {0.0: "1.116", 1.0: "0.6884", 5.0: "0.08772", 10.0: "0.00677", 30.0: "2.368e-07", 60.0: "5.01e-14"}

IDEAL = {
    **{f"p_err@{t:g}": f"{v} (Fig. 4; §13(a))" for t, v in IDEAL_TIMES.items()},
    "rms_position_error_window": "9.9e-16, the numerical floor (Fig. 4; §13(a), over [100, 300] s)",
    "max_force": "1.3151 (Fig. 7; §13(a))",
    "min_force": "-0.4983 (Fig. 7; §13(a))",
    "min_thrust": "1.0290 (Fig. 7; §13(a))",
    "max_thrust": "2.3101 (Fig. 7; §13(a))",
    "max_abs_phi": "0.0602 (Fig. 4; §13(a))",
    "max_abs_theta": "0.0565 (Fig. 4; §13(a))",
}

PRACTICAL = {
    case: {
        "status": "bounded (Figs. 9-11; §13(c))",
        "rms_position_error_window": f"{rms} (Fig. 9; §13(c), over [50, 300] s)",
        "max_force": "1.393 (Fig. 11; §13(c))",
        "max_force_lag": "0.793 (Fig. 11; §13(c))",
        "saturated_fraction_any": "0.319 (Fig. 11; §13(c))",
        "saturated_fraction_per_rotor": "0.157 (Fig. 11; §13(c))",
        "min_mu1": "0.660 (§13(c))",
    }
    for case, rms in (("rf", "0.0634"), ("helix", "0.0623"))
}

BREAKDOWN = {
    "rf": "the paper: bounded (Figs. 9-11); the reference (seed 12345): diverged at 1.07 s (μ1 → −4.52 N), §13(c)",
    "helix": "the paper: bounded (Figs. 9-11); the reference (seed 12345): diverged at 4.33 s (μ1 → −11.30 N), "
             "§13(c)",
}

GRID_COLUMNS = ("t5 [s]", "λ_y", "λ_z", "λ_x", "t1%_y", "t1%_z", "t1%_x")
GRID = {
    (0.1, 0.5): (6.10, 12.34, 0.99, 0.513, 0.12, 2.43, 9.12),
    (0.1, 1.5): (6.10, 12.33, 0.96, 0.513, 0.12, 3.67, 9.12),
    (0.1, 2.5): (6.10, 12.18, 0.98, 0.513, 0.12, 4.48, 9.12),
    (0.1, 3.5): (6.10, 12.17, 0.93, 0.513, 0.12, 5.17, 9.12),
    (0.1, 4.5): (6.10, 12.16, 0.86, 0.513, 0.12, 5.80, 9.12),
    (0.4, 0.5): (6.10, 1.74, 1.02, 0.513, 0.16, 2.88, 9.08),
    (0.4, 1.5): (6.10, 1.74, 0.97, 0.513, 0.16, 3.98, 9.08),
    (0.4, 2.5): (6.10, 1.73, 0.92, 0.513, 0.16, 4.74, 9.08),
    (0.4, 3.5): (6.10, 1.72, 0.86, 0.513, 0.16, 5.42, 9.08),
    (0.4, 4.5): (6.10, 1.71, 0.79, 0.513, 0.16, 6.08, 9.08),
    (0.7, 0.5): (6.10, 1.48, 1.05, 0.513, 0.42, 3.07, 9.03),
    (0.7, 1.5): (6.10, 1.49, 0.99, 0.513, 0.42, 4.07, 9.03),
    (0.7, 2.5): (6.10, 1.49, 0.94, 0.513, 0.42, 4.81, 9.03),
    (0.7, 3.5): (6.11, 1.48, 0.87, 0.513, 0.42, 5.49, 9.04),
    (0.7, 4.5): (6.11, 1.47, 0.79, 0.513, 0.42, 6.14, 9.04),
    (1.0, 0.5): (6.10, 1.39, 1.07, 0.513, 0.68, 3.24, 9.00),
    (1.0, 1.5): (6.10, 1.39, 1.02, 0.513, 0.68, 4.14, 9.00),
    (1.0, 2.5): (6.11, 1.39, 0.97, 0.513, 0.68, 4.86, 9.00),
    (1.0, 3.5): (6.11, 1.39, 0.89, 0.513, 0.68, 5.53, 9.00),
    (1.0, 4.5): (6.11, 1.39, 0.81, 0.513, 0.68, 6.17, 9.00),
}

CAPTIONS = {
    "fig3_path": "Fig. 3: the flown 3-D path p, the desired path p_d drawn on top, the starts of both marked",
    "fig4_errors": "Fig. 4: the tracking errors p~, p~', ξ and η~; for a long run the first 10 s (left) and "
                   "the norms over the whole run on a log axis (right)",
    "fig5_fast_states": "Fig. 5: the norms of the fast states y1, y2, y3 (first 10 s of a long ideal run)",
    "fig6_time_scales": "Fig. 6 (Fig. 10 for a practical run): the slow ‖x‖, medium ‖z‖ and fast ‖y‖ on a log "
                        "axis, the three time scales of the singular-perturbation design",
    "fig7_thrust_torques": "Fig. 7: the total thrust T at each recorded stage of the force chain and the "
                           "commanded torques; for a long run the first 10 s beside the whole run",
    "fig9_path_speed": "Fig. 9: the flown and desired 3-D path and their speed norms (measured speed in grey)",
    "fig11_rotor_forces": "Fig. 11: the four rotor forces at every stage of the run's force chain, m g / 4 and "
                          "the saturation limits of the run",
    "fig11_rotor_forces_zoom": "Fig. 11, 5 s zoomed from the start of the RMS window: the 10 ms sensor samples and "
                               "the actuator lag's response",
    "sweep_errors": "Fig. 4 over the grid: ‖p~‖ and ‖η~‖ over time, one colour per value of each varied parameter",
    "sweep_time_scales": "Figs. 5-6 over the grid: ‖x‖, ‖z‖, ‖y‖ over time, one colour per parameter value",
    "sweep_grid_rms": "the RMS of the five quantities over the RMS window at every grid point, breakdowns marked",
}


def caption(stem: str, prefix: str) -> str:
    """The caption of a figure file.

    Parameters
    ----------
    stem : str
        The file name without suffix (``fig4_errors``, ``heatmap_t5``, ...).
    prefix : str
        What run or stage it belongs to (``"paper-ideal (co-simulation)"``).

    Returns
    -------
    str
        ``"<prefix>: <what it shows>"``; a heat map is named by its metric.
    """
    if stem in CAPTIONS:
        return f"{prefix}: {CAPTIONS[stem]}"
    if stem.startswith("heatmap_"):
        return f"{prefix}: heat map of {stem[len('heatmap_'):]} over the (ε1, ε2) grid (mean over the points of a cell)"
    if stem.startswith("robustness"):
        return f"{prefix}: fraction of seeds that survive / their RMS ‖p~‖ per noise scale and ε1 ({stem})"
    return f"{prefix}: {stem}"


def printed_grid_table(pairs) -> str:
    """The printed decay table (§13(b)) for the grid points of a run, as markdown.

    Parameters
    ----------
    pairs : iterable of (float, float)
        The (ε1, ε2) pairs flown.

    Returns
    -------
    str
        The table; a pair the paper's grid does not have gets "–" cells.
    """
    lines = ["| ε1, ε2 | " + " | ".join(GRID_COLUMNS) + " |", "|---|" + "---|" * len(GRID_COLUMNS)]
    for e1, e2 in pairs:
        row = GRID.get((round(float(e1), 6), round(float(e2), 6)))
        cells = ([f"{v:.3f}" if name == "λ_x" else f"{v:.2f}" for name, v in zip(GRID_COLUMNS, row)] if row
                 else ["–"] * len(GRID_COLUMNS))
        lines.append(f"| {float(e1):g},{float(e2):g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
