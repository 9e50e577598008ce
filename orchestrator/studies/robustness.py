"""Robustness map: how much velocity and angular-rate noise the practical loop survives.

The paper's Section 6 noise (1.0 m/s on the measured velocity, 5.0 rad/s on the measured
body rates) breaks the loop down within seconds (every seed, by mu1 <= 0). The map answers
the question the paper leaves open: scale both amplitudes together,

    noise_v = s * 1.0 m/s,   noise_w = s * 5.0 rad/s,   s in ``scales`` (0 .. 1),

(the p and eta noise stay as the scenario has them), and for each scale s and each eps1 fly
the scenario under N noise seeds. A cell reports the fraction of the seeds that fly to the
stop time without breakdown, the RMS position error over the window of those that do
(mean, std, min, max) and the median time of the breakdowns of the others. A breakdown stops
its run at once (the Controller's mu1 <= 0 or tilt condition, an FMU error), so the
high-noise cells are cheap.

The runs are a sweep (``sweep.run_sweep`` with explicit points and a seed axis): every run
is determined by its parameters and its seed, so the same scales, eps1 values and seeds
give the same map. Writes into ``out_dir``: the sweep's point folders and summary,
``robustness.json`` (the map), ``robustness.md`` (Markdown table) and
``figures/robustness_survival.<fmt>`` and ``figures/robustness_rms.<fmt>`` (heat maps).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from ..master.failure import breakdown
from ..results.recorder import jsonable
from ..core.status import RunStatus
from ..core.atomic import open_atomic, write_text
from .sweep import SEED_PARAMETER, describe_values, run_sweep, seed_list
from ..system import ConfigurationError, load_system

# the paper's Section 6 noise amplitudes on the measured velocity and body rates, scale 1
PAPER_NOISE_V = 1.0     # m/s
PAPER_NOISE_W = 5.0     # rad/s
NOISE_V, NOISE_W, EPS1 = "sensor.noise_v", "sensor.noise_w", "controller.eps1"
# what the map needs: the true position error, the commanded and actuator forces, mu1
RECORD = (["plant.x", "plant.y", "plant.z", "trajectory.x_d", "trajectory.y_d", "trajectory.z_d", "controller.mu1"]
          + [f"controller.f{k}" for k in range(1, 5)] + [f"lag.f{k}" for k in range(1, 5)])
OUTPUT_INTERVAL = 0.05  # s: 20 Hz samples are plenty for an RMS over [50, 300] s and keep the folders small


def robustness_points(scales: Iterable[float], eps1: Iterable[float]) -> list[dict[str, float]]:
    """The sweep points of the map: one per (scale, eps1), scale outermost.

    Parameters
    ----------
    scales : iterable of float
        Noise scales s: noise_v = s PAPER_NOISE_V, noise_w = s PAPER_NOISE_W.
    eps1 : iterable of float
        Values of controller.eps1.

    Returns
    -------
    list of dict
        ``{"sensor.noise_v", "sensor.noise_w", "controller.eps1"}`` per point.
    """
    # rounded so that 0.03 * 5.0 reads 0.15 in folder names and tables
    return [{NOISE_V: round(s * PAPER_NOISE_V, 12), NOISE_W: round(s * PAPER_NOISE_W, 12), EPS1: e}
            for s in scales for e in eps1]


def _scale_of(point: Mapping[str, Any], scales: list[float]) -> float:
    """The scale a point was made from (the nearest, as noise_v = s * 1.0 is exact in floating point)."""
    value = float(point[NOISE_V]) / PAPER_NOISE_V
    return min(scales, key=lambda s: abs(s - value))


def robustness_map(rows: list[dict], scales: list[float], eps1: list[float]) -> list[dict]:
    """Cells of the map from the sweep rows: one per (eps1, scale), eps1 outermost.

    Each cell: ``eps1``, ``scale``, ``noise_v``, ``noise_w``, ``seeds``, ``runs``,
    ``survived`` (reached the stop time), ``survival`` (fraction), ``rms`` (describe_values
    of the survivors' ``rms_position_error_window``, m), ``breakdown_time_median`` (s, of the
    others), ``breakdown_times`` (in seed order), ``conditions`` ({condition: count}).

    Parameters
    ----------
    rows : list of dict
        The sweep's rows (``parameters``, ``status``, ``metrics``, ``breakdown``).
    scales : list of float
        The noise scales mapped.
    eps1 : list of float
        The eps1 values mapped.

    Returns
    -------
    list of dict
        The cells.
    """
    cells: dict[tuple[float, float], list[dict]] = {}
    for row in rows:
        point = row["parameters"]
        cells.setdefault((float(point[EPS1]), _scale_of(point, scales)), []).append(row)
    result = []
    for e in eps1:
        for s in scales:
            members = cells.get((float(e), float(s)), [])
            survivors = [r for r in members if r["status"] == RunStatus.COMPLETED]
            rms = [r["metrics"].get("rms_position_error_window") for r in survivors]
            times, conditions = [], {}
            for r in members:
                if r["status"] == RunStatus.COMPLETED:
                    continue
                info = r.get("breakdown") or breakdown(r.get("metrics") or {})
                if info is None:
                    conditions[r["status"]] = conditions.get(r["status"], 0) + 1
                    continue
                times.append(info["time_s"])
                conditions[info["condition"]] = conditions.get(info["condition"], 0) + 1
            finite_times = [t for t in times if isinstance(t, (int, float))]
            result.append({
                "eps1": float(e), "scale": float(s), "noise_v": round(s * PAPER_NOISE_V, 12),
                "noise_w": round(s * PAPER_NOISE_W, 12),
                "seeds": [r["parameters"].get(SEED_PARAMETER) for r in members], "runs": len(members),
                "survived": len(survivors), "survival": len(survivors) / len(members) if members else None,
                "rms": describe_values([float(v) for v in rms if isinstance(v, (int, float))]),
                "breakdown_time_median": float(np.median(finite_times)) if finite_times else None,
                "breakdown_times": times, "conditions": conditions,
            })
    return result


def _g(value: float) -> str:
    return f"{value:g}"


def markdown_table(cells: list[dict], *, scenario: str, stop_time: float, window=None) -> str:
    """Markdown table of the map: rows eps1, columns the scale s (noise_v = s m/s, noise_w = 5 s rad/s).

    A cell reads ``survived/runs`` then the survivors' RMS ||p~|| (mean ± std, mm) or, when
    none survived, the median breakdown time.

    Parameters
    ----------
    cells : list of dict
        The map (``robustness_map``).
    scenario : str
        Its scenario's name (for the caption).
    stop_time : float
        The runs' stop time, s.
    window : tuple of float, optional
        The RMS window, s.

    Returns
    -------
    str
        The caption and the table.
    """
    scales = sorted({c["scale"] for c in cells})
    eps1 = sorted({c["eps1"] for c in cells})
    by = {(c["eps1"], c["scale"]): c for c in cells}
    span = f" over [{window[0]:g}, {window[1]:g}] s" if window else ""
    lines = [f"Robustness of {scenario}: seeds that fly {stop_time:g} s without breakdown, and their RMS "
             f"||p~||{span} (mean ± std, mm); t_b = median breakdown time of the others.", "",
             "| eps1 \\ s (noise_v = s m/s, noise_w = 5 s rad/s) | "
             + " | ".join(f"s = {_g(s)} ({_g(s * PAPER_NOISE_V)} m/s, {_g(s * PAPER_NOISE_W)} rad/s)" for s in scales)
             + " |",
             "|---|" + "---|" * len(scales)]
    for e in eps1:
        row = []
        for s in scales:
            c = by.get((e, s))
            if c is None or not c["runs"]:
                row.append("–")
                continue
            text = f"{c['survived']}/{c['runs']}"
            rms = c["rms"]
            if rms["n"]:
                spread = f" ± {rms['std'] * 1e3:.1f}" if rms["std"] is not None else ""
                text += f", {rms['mean'] * 1e3:.1f}{spread} mm"
            if c["breakdown_time_median"] is not None:
                text += f", t_b = {c['breakdown_time_median']:.3g} s"
            row.append(text)
        lines.append(f"| {_g(e)} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def plot_map(cells: list[dict], out: Path, fmt: str = "png", title: str = "") -> list[Path]:
    """Heat maps of the survival fraction and of the survivors' mean RMS error (rows eps1, columns s).

    Parameters
    ----------
    cells : list of dict
        The map (``robustness_map``).
    out : pathlib.Path
        The figures folder.
    fmt : str, default "png"
        The figure format.
    title : str, default ""
        Prefix of the titles (the scenario).

    Returns
    -------
    list of pathlib.Path
        robustness_survival.<fmt> and robustness_rms.<fmt>.
    """
    from ..views.plots import plot_heatmap

    scales = sorted({c["scale"] for c in cells})
    eps1 = sorted({c["eps1"] for c in cells})
    by = {(c["eps1"], c["scale"]): c for c in cells}
    columns = [f"{_g(s)}\n({_g(s * PAPER_NOISE_V)}, {_g(s * PAPER_NOISE_W)})" for s in scales]
    rows = [_g(e) for e in eps1]
    survival = [[by[(e, s)]["survival"] if (e, s) in by else None for s in scales] for e in eps1]
    rms = [[(by[(e, s)]["rms"]["mean"] * 1e3 if (e, s) in by and by[(e, s)]["rms"]["n"] else None)
            for s in scales] for e in eps1]
    n = max((c["runs"] for c in cells), default=0)
    prefix = f"{title}: " if title else ""
    col_name = "noise scale s (noise_v [m/s], noise_w [rad/s])"
    return [
        plot_heatmap(survival, rows, columns, f"{prefix}fraction of {n} seeds flying without breakdown",
                     out / f"robustness_survival.{fmt}", row_name="eps1", col_name=col_name,
                     value_label="survival fraction", cell_format="{:.2f}", cmap="RdYlGn"),
        plot_heatmap(rms, rows, columns, f"{prefix}RMS ||p~|| of the survivors [mm] (grey: none survived)",
                     out / f"robustness_rms.{fmt}", row_name="eps1", col_name=col_name,
                     value_label="mean RMS ||p~|| [mm]", cell_format="{:.1f}", cmap="viridis"),
    ]


def run_robustness(scenario: str | os.PathLike, *, scales: Iterable[float], seeds: int | Iterable[int],
                   out_dir: str | os.PathLike, eps1: Iterable[float] | None = None, seed_start: int = 1,
                   workers: int | None = None, parameters: Mapping[str, Any] | Iterable[str] | None = None,
                   stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
                   output_interval: float | None = OUTPUT_INTERVAL, record: list[str] | None = None,
                   fmu_dirs: Iterable[os.PathLike] | None = None, fmt: str | None = "png",
                   results_format: str = "parquet", executor: str = "process", scheduler: str | None = None,
                   on_start: Callable[[int], None] | None = None,
                   progress: Callable[[dict], None] | None = None) -> dict:
    """Fly ``scenario`` for every scale, eps1 and seed; write and return the map.

    Parameters
    ----------
    scenario : str or os.PathLike
        A shipped scenario's name or a scenario file.
    scales : iterable of float
        Noise scales s (0 .. 1): noise_v = s * 1.0 m/s, noise_w = s * 5.0 rad/s.
    seeds : int or iterable of int
        Number N of seeds (seed_start .. seed_start + N - 1) or a list of seeds.
    out_dir : str or os.PathLike
        Where the sweep's folders, robustness.json, robustness.md and the figures go.
    eps1 : iterable of float, optional
        Values of controller.eps1 (default: the scenario's).
    seed_start : int, default 1
        The first seed when ``seeds`` is a number.
    workers : int, optional
        Parallel runs (as for ``sweep.run_sweep``).
    parameters : mapping or iterable of str, optional
        Overrides for every run (``--set``).
    stop_time, step : float, optional
        Experiment overrides, s.
    algorithm : str, optional
        Experiment override: the master algorithm.
    output_interval : float, optional
        What each run records at, s (default: 20 Hz).
    record : list of str, optional
        The recorded columns (default: those of RECORD the scenario has).
    fmu_dirs : iterable of os.PathLike, optional
        Folders to look for the FMUs in.
    fmt : str or None, default "png"
        Figure format, or None for no figures.
    results_format : str, default "parquet"
        As for ``sweep.run_sweep``.
    executor : str, default "process"
        As for ``sweep.run_sweep``.
    scheduler : str, optional
        As for ``sweep.run_sweep`` (the dask scheduler).
    on_start : callable, optional
        As for ``sweep.run_sweep``: called with the number of runs.
    progress : callable, optional
        As for ``sweep.run_sweep``: called with each finished row.

    Returns
    -------
    dict
        ``{"scenario", "stop_time_s", "scales", "eps1", "seeds", "cells", "files", "table", ...}``.

    Raises
    ------
    ConfigurationError
        For a negative or missing scale, or a scenario with [sweep] cases.
    """
    scales = [float(s) for s in scales]
    if not scales or any(not (s >= 0.0) for s in scales):
        raise ConfigurationError(f"the noise scales must be numbers >= 0, got {scales}")
    seeds = seed_list(seeds, seed_start)
    base = load_system(scenario, parameters=parameters, fmu_dirs=fmu_dirs, stop_time=stop_time, step=step,
                       algorithm=algorithm)
    if base.sweep_cases:
        raise ConfigurationError(f"robustness maps one scenario; {base.name} has [sweep] cases "
                                 f"({', '.join(base.sweep_cases)}): map a scenario of one case instead")
    if eps1 is None:
        eps1 = [float(base.instances["controller"].parameters.get("eps1", 1.0))] if "controller" in base.instances \
            else [1.0]
    eps1 = [float(e) for e in eps1]
    record = list(RECORD) if record is None else list(record)
    record = [c for c in record if c.split(".", 1)[0] in base.instances]
    out = Path(out_dir)
    rows = run_sweep(scenario, out_dir=out, workers=workers, parameters=parameters, stop_time=stop_time,
                     step=step, algorithm=algorithm, output_interval=output_interval, record=record,
                     fmu_dirs=fmu_dirs,
                     seeds=seeds, points=robustness_points(scales, eps1), results_format=results_format,
                     executor=executor, scheduler=scheduler, on_start=on_start, progress=progress)
    cells = robustness_map(rows, scales, eps1)
    stop = base.experiment.stop_time
    window = next((r["metrics"].get("rms_window") for r in rows if r["metrics"].get("rms_window")), None)
    result = {"scenario": base.name, "stop_time_s": stop, "scales": scales, "eps1": eps1, "seeds": seeds,
              "noise_v_per_scale": PAPER_NOISE_V, "noise_w_per_scale": PAPER_NOISE_W, "rms_window": window,
              "parameters": dict(parameters) if isinstance(parameters, Mapping) else list(parameters or []),
              "cells": cells}
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(cells, scenario=base.name, stop_time=stop, window=window)
    write_text(out / "robustness.md", table)
    files = [out / "robustness.json", out / "robustness.md"]
    if fmt:
        files += plot_map(cells, out / "figures", fmt, base.name)
    result["files"] = [str(f) for f in files]
    with open_atomic(out / "robustness.json", "w") as f:
        json.dump(jsonable(result), f, indent=2)
        f.write("\n")
    result["table"] = table
    return result
