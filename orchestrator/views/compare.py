"""Two runs side by side: the largest difference of every variable they share, and when it occurs.

``compare_runs(a, b)`` reads two run folders (``run``, ``reference``, a sweep's point folder)
and returns a ``Comparison``: for every column both record, the largest absolute difference
``|a - b|``, the time it occurs and both values there; and the position difference
``p_a - p_b`` (``plant.x``, ``plant.y``, ``plant.z``) over time when both have it.

The two runs are compared at the times of the first. When the second recorded the same
times (the usual case: same output interval) the values are subtracted sample by sample;
otherwise the second run is interpolated linearly onto the first's times inside the span
both cover (``Comparison.interpolated`` says so), which adds an interpolation error of the
order of the recording interval squared times the signal's second derivative.

``write_comparison`` writes ``differences.csv`` and ``position_difference.<fmt>`` into a folder.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..results.recorder import Results

__all__ = ["Difference", "Comparison", "compare_runs", "compare_results", "format_comparison",
           "write_comparison", "position_figure", "position_columns"]

#: the position columns of the plant, whose difference is drawn
POSITION = ("plant.x", "plant.y", "plant.z")
#: two time grids are the same when they agree to this [s]
TIME_TOLERANCE = 1e-9


def position_columns() -> tuple[str, str, str]:
    """The columns whose difference ``Comparison.position_difference`` holds.

    Returns
    -------
    tuple of str
        ``("plant.x", "plant.y", "plant.z")``.
    """
    return POSITION


@dataclass(frozen=True)
class Difference:
    """The largest difference of one variable between two runs.

    Parameters
    ----------
    column : str
        The ``<instance>.<variable>`` name.
    max_abs : float or None
        ``max |a - b|`` over the compared times; None when no time has a finite value in both runs.
    time : float or None
        The (first) time it occurs, s.
    value_a, value_b : float or None
        The values of the two runs there.
    """

    column: str
    max_abs: float | None
    time: float | None
    value_a: float | None
    value_b: float | None


@dataclass
class Comparison:
    """What ``compare_results`` finds.

    Parameters
    ----------
    name_a, name_b : str
        The names of the runs (their folders).
    time : numpy.ndarray
        The compared times, s.
    differences : list of Difference
        One per common column, in the first run's column order.
    interpolated : bool
        The second run was interpolated onto the first's times (different recordings).
    only_a, only_b : list of str
        The columns only one of the runs recorded.
    position_difference : numpy.ndarray or None
        ``(n, 3)`` array of ``p_a - p_b`` at ``time``, None when a position column is missing.
    """

    name_a: str
    name_b: str
    time: np.ndarray
    differences: list[Difference]
    interpolated: bool
    only_a: list[str] = field(default_factory=list)
    only_b: list[str] = field(default_factory=list)
    position_difference: np.ndarray | None = None

    def largest_position_difference(self) -> tuple[float, float] | None:
        """The largest ``||p_a - p_b||`` and its time.

        Returns
        -------
        tuple of float or None
            ``(distance [m], time [s])``, None without position columns or finite values.
        """
        if self.position_difference is None or not len(self.time):
            return None
        norm = np.linalg.norm(self.position_difference, axis=1)
        if not np.isfinite(norm).any():
            return None
        k = int(np.nanargmax(norm))
        return float(norm[k]), float(self.time[k])


def _read(folder: str | os.PathLike) -> Results:
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such run folder")
    return Results.read(folder)


def compare_runs(a: str | os.PathLike, b: str | os.PathLike) -> Comparison:
    """Compare the recordings of two run folders.

    Parameters
    ----------
    a, b : str or os.PathLike
        Run folders (each with results.csv or results.parquet).

    Returns
    -------
    Comparison
        ``b`` compared at the times of ``a``.

    Raises
    ------
    FileNotFoundError
        A folder does not exist or holds no results file.
    ValueError
        The runs share no variable or no time span.
    """
    return compare_results(_read(a), _read(b), Path(a).name, Path(b).name)


def compare_results(a: Results, b: Results, name_a: str = "A", name_b: str = "B") -> Comparison:
    """Compare two recordings (see the module docstring for the time alignment).

    Parameters
    ----------
    a, b : Results
        The recordings.
    name_a, name_b : str, optional
        Their names in the comparison.

    Returns
    -------
    Comparison
        ``b`` compared at the times of ``a``.

    Raises
    ------
    ValueError
        The runs share no variable, or their time spans do not overlap.
    """
    common = [c for c in a.columns if c in b and c != "time"]
    if not common:
        raise ValueError(f"{name_a} and {name_b} record no variable in common")
    same_grid = len(a.time) == len(b.time) and np.allclose(a.time, b.time, rtol=0, atol=TIME_TOLERANCE)
    if same_grid:
        keep = np.ones(len(a.time), dtype=bool)
    else:
        if not len(a.time) or not len(b.time):
            raise ValueError(f"{name_a if not len(a.time) else name_b} recorded no sample")
        start, end = max(a.time[0], b.time[0]), min(a.time[-1], b.time[-1])
        keep = (a.time >= start - TIME_TOLERANCE) & (a.time <= end + TIME_TOLERANCE)
        if not keep.any():
            raise ValueError(f"{name_a} ({a.time[0]:g} to {a.time[-1]:g} s) and {name_b} "
                             f"({b.time[0]:g} to {b.time[-1]:g} s) cover no common time")
    time = a.time[keep]

    def second(column: str) -> np.ndarray:
        values = np.asarray(b[column], dtype=float)
        return values if same_grid else np.interp(time, b.time, values)

    differences = []
    for column in common:
        va, vb = np.asarray(a[column], dtype=float)[keep], second(column)
        d = np.abs(va - vb)
        finite = np.isfinite(d)
        if not finite.any():
            differences.append(Difference(column, None, None, None, None))
            continue
        k = int(np.argmax(np.where(finite, d, -1.0)))
        differences.append(Difference(column, float(d[k]), float(time[k]), float(va[k]), float(vb[k])))
    position = None
    if all(c in common for c in POSITION):
        position = np.column_stack([np.asarray(a[c], dtype=float)[keep] - second(c) for c in POSITION])
    return Comparison(name_a, name_b, time, differences, not same_grid,
                      only_a=[c for c in a.columns if c not in b], only_b=[c for c in b.columns if c not in a],
                      position_difference=position)


def _g(value: float | None, digits: int = 4) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def format_comparison(comparison: Comparison) -> str:
    """The comparison as a plain-text table, one line per common variable.

    Parameters
    ----------
    comparison : Comparison
        What ``compare_results`` returned.

    Returns
    -------
    str
        The heading, the table (variable, largest |A - B|, time, both values) and a line on the
        columns only one run has.
    """
    c = comparison
    span = f"{c.time[0]:g} to {c.time[-1]:g} s" if len(c.time) else "no time"
    how = (f"{c.name_b} interpolated linearly onto the {len(c.time)} times of {c.name_a}" if c.interpolated
           else f"{len(c.time)} common times")
    lines = [f"A = {c.name_a}, B = {c.name_b}: {len(c.differences)} common variables, {span} ({how})"]
    largest = c.largest_position_difference()
    if largest is not None:
        lines.append(f"largest position difference ||p_A - p_B|| = {largest[0]:.4g} m at t = {largest[1]:.6g} s")
    width = max(len("variable"), *(len(d.column) for d in c.differences))
    lines.append(f"{'variable':<{width}}  {'max |A - B|':>11}  {'at t [s]':>10}  {'A':>11}  {'B':>11}")
    for d in c.differences:
        lines.append(f"{d.column:<{width}}  {_g(d.max_abs):>11}  {_g(d.time, 6):>10}  "
                     f"{_g(d.value_a, 6):>11}  {_g(d.value_b, 6):>11}")
    for name, only in ((c.name_a, c.only_a), (c.name_b, c.only_b)):
        if only:
            lines.append(f"only in {name} ({len(only)}): {', '.join(only)}")
    return "\n".join(lines)


def write_comparison(comparison: Comparison, out_dir: str | os.PathLike, fmt: str = "png") -> list[Path]:
    """Write ``differences.csv`` and, with position columns, ``position_difference.<fmt>``.

    Parameters
    ----------
    comparison : Comparison
        What ``compare_results`` returned.
    out_dir : str or os.PathLike
        The folder (created).
    fmt : str, optional
        Figure format (default ``"png"``).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    from ..results.store import write_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    c = comparison
    write_table(out, "differences", ["variable", "max_abs_difference", "time_s", "value_a", "value_b"],
                [[d.column, d.max_abs, d.time, d.value_a, d.value_b] for d in c.differences])
    written = [out / "differences.csv", out / "differences.parquet"]
    if c.position_difference is not None:
        from .plots.common import save_figure

        written.append(save_figure(position_figure(c), out / f"position_difference.{fmt}"))
    return written


def position_figure(comparison: Comparison):
    """The position difference over time: ``x_A - x_B``, ``y_A - y_B``, ``z_A - z_B`` above,
    ``||p_A - p_B||`` on a log axis below, its largest value marked.

    Parameters
    ----------
    comparison : Comparison
        With ``position_difference`` (not None).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not saved).
    """
    from matplotlib.figure import Figure

    c = comparison
    d = c.position_difference
    norm = np.linalg.norm(d, axis=1)
    fig = Figure(figsize=(9, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j, axis in enumerate("xyz"):
        ax1.plot(c.time, d[:, j], lw=1, label=f"{axis}_A − {axis}_B")
    ax1.set_ylabel("difference [m]")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0, fontsize="small")
    ax1.grid(True, alpha=0.3)
    positive = norm > 0
    if positive.any():
        ax2.semilogy(c.time[positive], norm[positive], lw=1, color="k")
    ax2.set_ylabel("‖p_A − p_B‖ [m] (log)")
    ax2.set_xlabel("t [s]")
    ax2.grid(True, which="both", alpha=0.3)
    largest = c.largest_position_difference()
    if largest is not None and largest[0] > 0:
        ax2.plot([largest[1]], [largest[0]], "o", color="C3", label=f"largest: {largest[0]:.3g} m at {largest[1]:.4g} s")
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0, fontsize="small")
    fig.suptitle(f"Position difference A − B: A = {c.name_a}, B = {c.name_b}"
                 + (" (B interpolated)" if c.interpolated else ""), fontsize="medium")
    return fig
