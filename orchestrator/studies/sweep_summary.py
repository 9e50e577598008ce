"""The summaries of a sweep: summary.json, summary.parquet / summary.csv, and the Monte Carlo statistics.

``write_summary`` writes them for a sweep (or one case of it) from its rows (``sweep.run_sweep``);
``seed_statistics`` groups the rows that differ only in ``sensor.seed`` and describes their main
metrics (``STATISTICS_METRICS``), ``statistics_table`` prints that. With both epsilons on the
grid, ``write_summary`` also writes decay_table.md (``metrics.decay_table``).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..core.atomic import open_atomic, write_text
from ..core.names import EPSILONS
from ..master.failure import breakdown
from ..results.recorder import jsonable
from ..core.status import PointStatus
from ..results.store import write_table

_SUMMARY_SKIP = {"retried_after", "parameters", "step_order", "notes", "error", "status", "scenario", "metrics_errors"}
SEED_PARAMETER = "sensor.seed"
# metrics summarised over the seeds of a group: (key, label, unit)
STATISTICS_METRICS = (
    ("rms_position_error_window", "RMS ||p~|| over the window", "m"),
    ("max_force", "max commanded force", "N"),
    ("max_force_lag", "max actuator force", "N"),
    ("min_force_lag", "min actuator force", "N"),
    ("saturated_fraction_any", "fraction of time saturated (any rotor)", "-"),
    ("saturated_fraction_per_rotor", "fraction of time saturated (per rotor)", "-"),
    ("force_hf_fraction", "power fraction of f_cmd above 5 Hz", "-"),
    ("min_mu1", "min mu1", "N"),
    ("t_end", "time flown", "s"),
)


def _group_key(row: dict) -> tuple:
    return (row.get("case"),) + tuple(sorted((k, repr(v)) for k, v in row["parameters"].items()
                                             if k != SEED_PARAMETER))


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def describe_values(values: list[float]) -> dict:
    """Count, mean, sample standard deviation, min and max of finite values.

    Parameters
    ----------
    values : list of float
        The values (the caller leaves out the non-finite ones).

    Returns
    -------
    dict
        ``{"n", "mean", "std", "min", "max"}``; ``std`` uses ddof = 1 and is None for fewer than two
        values; all but ``n`` are None for no values.
    """
    v = np.array(values, float)
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else None,
            "min": float(v.min()), "max": float(v.max())}


def seed_statistics(rows: list[dict], metrics: Iterable[str] | None = None) -> list[dict]:
    """Monte Carlo summary: the rows that differ only in ``sensor.seed`` form a group.

    Groups are in the order of their first row.

    Parameters
    ----------
    rows : list of dict
        The sweep's summary rows.
    metrics : iterable of str, optional
        The metrics to describe (default: the keys of ``STATISTICS_METRICS``).

    Returns
    -------
    list of dict
        Per group: its ``case``, ``parameters`` (without the seed), ``seeds``, ``runs``,
        ``completed`` (how many reached the stop time), ``breakdown_times`` (s, of the runs that
        stopped on an FMU failure, in seed order) and ``breakdown_conditions`` (count per
        condition), and ``metrics``: ``describe_values`` of each metric over the runs that have a
        finite value of it.
    """
    keys = [k for k, _, _ in STATISTICS_METRICS] if metrics is None else list(metrics)
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(_group_key(row), []).append(row)
    result = []
    for members in groups.values():
        first = members[0]
        parameters = {k: v for k, v in first["parameters"].items() if k != SEED_PARAMETER}
        failed = [r for r in members if r["status"] != PointStatus.COMPLETED]
        times, conditions = [], {}
        for r in failed:
            info = r.get("breakdown") or breakdown(r.get("metrics") or {})
            if info is not None:
                times.append(info["time_s"])
                conditions[info["condition"]] = conditions.get(info["condition"], 0) + 1
        entry = {"case": first.get("case"), "parameters": parameters,
                 "seeds": [r["parameters"].get(SEED_PARAMETER) for r in members],
                 "runs": len(members), "completed": len(members) - len(failed),
                 "breakdown_times": times, "breakdown_conditions": conditions, "metrics": {}}
        for key in keys:
            values = [_number((r.get("metrics") or {}).get(key)) for r in members]
            entry["metrics"][key] = describe_values([v for v in values if v is not None])
        result.append(entry)
    return result


def _fmt(value, digits: int = 4) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def statistics_table(statistics: list[dict], metrics: Iterable[str] = ("rms_position_error_window", "max_force",
                                                                      "saturated_fraction_any")) -> str:
    """Plain-text table of ``seed_statistics``: one line per group.

    Parameters
    ----------
    statistics : list of dict
        The result of ``seed_statistics``.
    metrics : iterable of str, optional
        The metrics shown, ``mean ± std [min, max]`` each (default: the RMS position error over
        the window, the largest commanded force and the saturated fraction).

    Returns
    -------
    str
        The table: parameters, completed runs, median breakdown time, and the metrics.
    """
    metrics = list(metrics)
    labels = {k: f"{label} [{unit}]" for k, label, unit in STATISTICS_METRICS}
    names = sorted({k for s in statistics for k in s["parameters"]})
    has_case = any(s["case"] is not None for s in statistics)
    header = (["case"] if has_case else []) + names + ["completed", "breakdown t [s] median"] + \
        [labels.get(k, k) + " mean ± std [min, max]" for k in metrics]
    lines = []
    for s in statistics:
        cells = ([s["case"] or ""] if has_case else []) + [str(s["parameters"].get(n, "")) for n in names]
        cells.append(f"{s['completed']}/{s['runs']}")
        times = [t for t in s["breakdown_times"] if t is not None]
        cells.append(_fmt(float(np.median(times)), 3) if times else "–")
        for key in metrics:
            d = s["metrics"].get(key) or {"n": 0}
            if not d["n"]:
                cells.append("–")
            else:
                cells.append(f"{_fmt(d['mean'])} ± {_fmt(d['std'], 2)} [{_fmt(d['min'])}, {_fmt(d['max'])}]"
                             + (f" (n={d['n']})" if d["n"] != s["runs"] else ""))
        lines.append(cells)
    widths = [max(len(header[j]), *(len(line[j]) for line in lines)) for j in range(len(header))]
    text = ["  ".join(h.ljust(w) for h, w in zip(header, widths))]
    text += ["  ".join(c.ljust(w) for c, w in zip(line, widths)) for line in lines]
    return "\n".join(text) + "\n"


def _write_statistics_csv(path: Path, statistics: list[dict]) -> None:
    names = sorted({k for s in statistics for k in s["parameters"]})
    metric_keys = sorted({k for s in statistics for k in s["metrics"]},
                         key=lambda k: [m for m, _, _ in STATISTICS_METRICS].index(k)
                         if k in [m for m, _, _ in STATISTICS_METRICS] else 99)
    with open_atomic(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["case", *names, "runs", "completed", "breakdown_time_median",
                         *[f"{k}_{s}" for k in metric_keys for s in ("n", "mean", "std", "min", "max")]])
        for s in statistics:
            times = [t for t in s["breakdown_times"] if t is not None]
            row = [s["case"] or "", *[s["parameters"].get(n, "") for n in names], s["runs"], s["completed"],
                   float(np.median(times)) if times else ""]
            for key in metric_keys:
                d = s["metrics"][key]
                row += ["" if d[x] is None else d[x] for x in ("n", "mean", "std", "min", "max")]
            writer.writerow(row)


def _write_decay_table(out: Path, grid: Mapping[str, list], rows: list[dict]) -> None:
    """decay_table.md: the decay time scales (``metrics.decay_table``) per (eps1, eps2) point, when the grid has both."""
    if not all(key in grid for key in EPSILONS):
        return
    from ..analysis.metrics import decay_table

    table = [(float(row["parameters"][EPSILONS[0]]), float(row["parameters"][EPSILONS[1]]),
              row["metrics"] if row["status"] == PointStatus.COMPLETED else {}) for row in rows]
    failed = [f"- {row['folder']}: {row['error']}" for row in rows if row["status"] != PointStatus.COMPLETED]
    text = decay_table(table) + ("\nRuns that did not complete (their cells are empty):\n\n"
                                 + "\n".join(failed) + "\n" if failed else "")
    write_text(out / "decay_table.md", text)


def write_summary(out: Path, scenario: str, grid: Mapping[str, list], rows: list[dict], *,
                  case: str | None = None, case_parameters: Mapping[str, Any] | None = None,
                  cases: Mapping[str, Mapping[str, Any]] | None = None) -> None:
    """Write the summaries of a sweep (or of one case of it) into ``out``.

    summary.json holds everything; summary.parquet and summary.csv one line per point (index,
    folder, case, the grid parameters, status, error and the scalar metrics; the same columns in
    both, see ``store.write_table``). With a seed axis also the ``statistics`` (summary.json) and
    statistics.csv; with both epsilons on the grid also decay_table.md (``metrics.decay_table``).

    Parameters
    ----------
    out : pathlib.Path
        The folder (created).
    scenario : str
        The scenario's name.
    grid : mapping of str to list
        The sweep's grid (the seed axis included).
    rows : list of dict
        The summary rows.
    case : str, optional
        The case these rows are of (a case's own summary).
    case_parameters : mapping of str to object, optional
        That case's parameter values.
    cases : mapping of str to mapping, optional
        All cases and their parameter values (the summary of all of them).
    """
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"scenario": scenario, "grid": dict(grid)}
    if case is not None:
        summary.update(case=case, case_parameters=dict(case_parameters or {}))
    if cases:
        summary["cases"] = {k: dict(v) for k, v in cases.items()}
    summary["points"] = rows
    unfinished = [row["folder"] for row in rows if row["status"] in (PointStatus.NOT_RUN, PointStatus.INTERRUPTED)]
    summary["complete"] = not unfinished
    if unfinished:
        summary["unfinished"] = unfinished      # run them with --resume
    if SEED_PARAMETER in grid:
        summary["statistics"] = seed_statistics(rows)
        _write_statistics_csv(out / "statistics.csv", summary["statistics"])
    with open_atomic(out / "summary.json", "w") as f:
        json.dump(jsonable(summary), f, indent=2)
        f.write("\n")
    metric_keys: list[str] = []
    for row in rows:
        for key, value in row["metrics"].items():
            if key not in _SUMMARY_SKIP and key not in metric_keys and (
                    value is None or isinstance(value, (int, float, bool, str))):
                metric_keys.append(key)
    _write_decay_table(out, grid, rows)
    with_case = any(row.get("case") is not None for row in rows) and case is None
    columns = ["index", "folder", *(["case"] if with_case else []), *grid, "status", "error", *metric_keys]
    table = [[row["index"], row["folder"], *([row.get("case")] if with_case else []),
              *[row["parameters"].get(k) for k in grid], row["status"], row["error"] or None,
              *[row["metrics"].get(k) for k in metric_keys]] for row in rows]
    write_table(out, "summary", columns, table)
