"""Parameter sweeps: one run per point of a grid, in parallel worker processes.

Each worker process loads its own FMUs (an FMU instance cannot be shared between
processes, and pythonfmu FMUs hold the GIL, so threads would gain nothing). Every point
writes its own folder ``<out>/<NNN>_<instance.parameter=value>_...``; the sweep writes
``summary.csv`` and ``summary.json`` with the parameters, status and metrics of every point.
"""
from __future__ import annotations

import csv
import itertools
import json
import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .recorder import _jsonable
from .system import ConfigurationError, Problem, load_system, parse_assignment

log = logging.getLogger(__name__)

_SUMMARY_SKIP = {"parameters", "step_order", "notes", "error", "status", "scenario", "metrics_errors"}


def parse_grid(specs: Iterable[str]) -> dict[str, list[str]]:
    """``["controller.eps1=0.1,0.4", ...]`` -> ``{"controller.eps1": ["0.1", "0.4"]}`` (values as text)."""
    grid: dict[str, list[str]] = {}
    for spec in specs:
        instance, variable, values = parse_assignment(spec)
        items = [v.strip() for v in values.split(",")]
        if not all(items):
            raise ConfigurationError(f"--grid '{spec}': empty value in the list")
        grid[f"{instance}.{variable}"] = items
    return grid


def grid_points(grid: Mapping[str, list]) -> list[dict[str, Any]]:
    """Cartesian product of the grid, the last key varying fastest."""
    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


def point_folder(index: int, point: Mapping[str, Any]) -> str:
    """Folder name of one point: ``003_controller.eps1=0.1_controller.eps2=2.5``."""
    parts = [f"{key}={value}" for key, value in point.items()]
    return "_".join([f"{index:03d}"] + parts).replace(os.sep, "-")


def _run_point(task: dict) -> dict:
    """Worker: load the scenario with this point's overrides, run it, return its summary row."""
    logging.basicConfig(level=task["log_level"], format="%(levelname)s: %(message)s")
    logging.getLogger("orchestrator.system").setLevel(logging.ERROR)    # shown once by the parent
    from .master import SimulationError, run

    row = {"index": task["index"], "folder": task["folder"], "parameters": task["point"]}
    try:
        system = load_system(task["scenario"], parameters={**task["parameters"], **task["point"]},
                             fmu_dirs=task["fmu_dirs"], **task["experiment"])
        results = run(system, out_dir=task["out_dir"])
        row.update(status="completed", error=None, metrics=results.metrics)
    except SimulationError as exc:
        metrics = exc.results.metrics if exc.results is not None else {}
        row.update(status="failed", error=str(exc), metrics=metrics)
    except Exception as exc:        # a point that breaks must not take the sweep down
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", metrics={})
    return row


def run_sweep(scenario: str | os.PathLike, grid: Mapping[str, list] | None = None, *,
              out_dir: str | os.PathLike, workers: int | None = None,
              parameters: Mapping[str, Any] | Iterable[str] | None = None,
              stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
              output_interval: float | None = None, fmu_dirs: Iterable[os.PathLike] | None = None,
              on_start: Callable[[int], None] | None = None,
              progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Run every point of ``grid`` (default: the scenario's ``[sweep] grid``; keys given here
    replace or extend it) and return one summary row per point, in grid order.

    scenario     shipped name or path; out_dir: folder of the point folders and the summaries
    workers      worker processes (default: the number of CPUs; 1: run in this process)
    parameters   overrides applied to every point (``{"i.p": v}`` or ``["i.p=v", ...]``)
    stop_time, step, algorithm, output_interval: experiment overrides for every point
    on_start     called with the number of points once they are validated
    progress     called with each finished row (e.g. to advance a progress bar)

    Every point is validated before the first one runs (ConfigurationError lists all problems).
    """
    if parameters is not None and not isinstance(parameters, Mapping):
        parsed = {}
        for text in parameters:
            instance, variable, value = parse_assignment(text)
            parsed[f"{instance}.{variable}"] = value
        parameters = parsed
    parameters = dict(parameters or {})
    experiment = {k: v for k, v in dict(stop_time=stop_time, step=step, algorithm=algorithm,
                                         output_interval=output_interval).items() if v is not None}
    fmu_dirs = [str(d) for d in fmu_dirs] if fmu_dirs is not None else None
    base = load_system(scenario, parameters=parameters, fmu_dirs=fmu_dirs, **experiment)
    full_grid = dict(base.sweep)
    full_grid.update(grid or {})
    if not full_grid:
        raise ConfigurationError(Problem("nothing to sweep: give --grid instance.parameter=v1,v2,..."
                                         " or a [sweep] grid in the scenario", base.file))
    points = grid_points(full_grid)
    problems = []
    for point in points:
        try:
            load_system(base.file, parameters={**parameters, **point}, fmu_dirs=fmu_dirs, **experiment)
        except ConfigurationError as exc:
            problems += [p for p in exc.problems if p not in problems]
    if problems:
        raise ConfigurationError(problems, base.file)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    level = logging.getLogger().getEffectiveLevel()
    tasks = []
    for index, point in enumerate(points):
        folder = point_folder(index, point)
        tasks.append(dict(index=index, folder=folder, point=point, scenario=str(base.file),
                          parameters=parameters, experiment=experiment, fmu_dirs=fmu_dirs,
                          out_dir=str(out / folder), log_level=level))

    if on_start:
        on_start(len(tasks))
    rows: list[dict] = []
    workers = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
    try:
        if workers == 1:
            for task in tasks:
                rows.append(_run_point(task))
                if progress:
                    progress(rows[-1])
        else:
            # spawn: workers start clean, without this process's threads or loaded libraries
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                futures = [pool.submit(_run_point, task) for task in tasks]
                try:
                    for future in as_completed(futures):
                        rows.append(future.result())
                        if progress:
                            progress(rows[-1])
                except BaseException:
                    for future in futures:
                        future.cancel()
                    raise
    finally:
        rows.sort(key=lambda r: r["index"])
        write_summary(out, base.name, full_grid, rows)
    return rows


def write_summary(out: Path, scenario: str, grid: Mapping[str, list], rows: list[dict]) -> None:
    """summary.json (everything) and summary.csv (one line per point, scalar metrics)."""
    with open(out / "summary.json", "w") as f:
        json.dump(_jsonable({"scenario": scenario, "grid": dict(grid), "points": rows}), f, indent=2)
        f.write("\n")
    metric_keys: list[str] = []
    for row in rows:
        for key, value in row["metrics"].items():
            if key not in _SUMMARY_SKIP and key not in metric_keys and (
                    value is None or isinstance(value, (int, float, bool, str))):
                metric_keys.append(key)
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["index", "folder", *grid, "status", "error", *metric_keys])
        for row in rows:
            values = [row["parameters"].get(k) for k in grid]
            metrics = _jsonable(row["metrics"])
            writer.writerow([row["index"], row["folder"], *values, row["status"], row["error"] or "",
                             *["" if metrics.get(k) is None else metrics.get(k) for k in metric_keys]])
