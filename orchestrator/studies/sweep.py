"""Parameter sweeps: one run per point of a grid, in parallel worker processes or on Dask.

Each worker process loads its own FMUs (an FMU instance cannot be shared between
processes, and pythonfmu FMUs hold the GIL, so threads would gain nothing); with
``executor="dask"`` the runs go to a Dask cluster instead (``orchestrator.studies.executors``). Every
point writes its own folder ``<out>/<NNN>_<instance.parameter=value>_...`` (results.parquet
or results.csv, metrics.json); the sweep writes ``summary.parquet``, ``summary.csv`` (the
same columns) and ``summary.json`` with the parameters, status and metrics of every point.

Cases: a scenario whose ``[sweep]`` names ``cases`` (named parameter sets, see
``system``) runs the grid once per case, into ``<out>/<case>/`` (each with its own summary),
and writes the summary of all of them into ``<out>/`` (folders ``<case>/<NNN>_...``).
Precedence of the values of one point: scenario < case < ``parameters`` (``--set``) < grid point.

Monte Carlo: ``seeds`` adds the axis ``sensor.seed`` (varying fastest). Points that differ
only in the seed form a group; ``seed_statistics`` gives the mean, sample standard deviation,
min and max of the main metrics of each group (and how many of its runs completed, and when
the others broke down), written as ``statistics`` into summary.json and as statistics.csv.

The summaries and the statistics are written by ``orchestrator.studies.sweep_summary`` (its public names
are importable from here too); each point runs in ``executors.run_point``.
"""
from __future__ import annotations

import itertools
import json
import logging
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

from .executors import check_executor, run_on_dask, run_point
from ..master.failure import breakdown
from ..master.run_identity import experiment_identity
from ..results.recorder import jsonable
from ..core.status import PointStatus, RunStatus
from ..results.store import PARTIALS, check_format, read_results, results_file
from .sweep_summary import (SEED_PARAMETER, STATISTICS_METRICS, describe_values, seed_statistics,  # noqa: F401
                            statistics_table, write_summary)
from ..system import ConfigurationError, Problem, load_system, parse_assignment

log = logging.getLogger(__name__)


def parse_grid(specs: Iterable[str]) -> dict[str, list[str]]:
    """Parse ``--grid`` assignments into a grid.

    Parameters
    ----------
    specs : iterable of str
        ``"instance.parameter=v1,v2,..."`` each.

    Returns
    -------
    dict of str to list of str
        ``["controller.eps1=0.1,0.4"]`` -> ``{"controller.eps1": ["0.1", "0.4"]}`` (values as text);
        a later assignment of the same key replaces an earlier one.

    Raises
    ------
    ConfigurationError
        For an assignment that is not ``instance.parameter=values``, or an empty value in a list.
    """
    grid: dict[str, list[str]] = {}
    for spec in specs:
        instance, variable, values = parse_assignment(spec)
        items = [v.strip() for v in values.split(",")]
        if not all(items):
            raise ConfigurationError(f"--grid '{spec}': empty value in the list")
        grid[f"{instance}.{variable}"] = items
    return grid


def grid_points(grid: Mapping[str, list]) -> list[dict[str, Any]]:
    """Cartesian product of the grid, the last key varying fastest.

    Parameters
    ----------
    grid : mapping of str to list
        ``{"instance.parameter": [values]}``.

    Returns
    -------
    list of dict
        One ``{"instance.parameter": value}`` per point.
    """
    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


def point_folder(index: int, point: Mapping[str, Any]) -> str:
    """Folder name of one point: ``003_controller.eps1=0.1_controller.eps2=2.5``.

    Parameters
    ----------
    index : int
        The point's index (written with at least three digits).
    point : mapping of str to object
        Its parameter values, in grid order.

    Returns
    -------
    str
        The name, with any path separator in it replaced by ``-``.
    """
    parts = [f"{key}={value}" for key, value in point.items()]
    return "_".join([f"{index:03d}"] + parts).replace(os.sep, "-")


def seed_list(seeds: int | Iterable[int] | None, first: int = 1) -> list[int] | None:
    """The seeds of a Monte Carlo sweep.

    Parameters
    ----------
    seeds : int or iterable of int or None
        A number N, or a list of seeds (taken as given), or None (no seed axis).
    first : int, optional
        The first seed when ``seeds`` is a number (default 1).

    Returns
    -------
    list of int or None
        ``first, first + 1, ..., first + N - 1`` for a number, the list for a list, None for None.

    Raises
    ------
    ConfigurationError
        For a number below 1 or an empty list.
    """
    if seeds is None:
        return None
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ConfigurationError(f"the number of seeds must be >= 1, got {seeds}")
        return list(range(first, first + seeds))
    values = [int(s) for s in seeds]
    if not values:
        raise ConfigurationError("the list of seeds is empty")
    return values




def run_sweep(scenario: str | os.PathLike, grid: Mapping[str, list] | None = None, *,
              out_dir: str | os.PathLike, workers: int | None = None,
              parameters: Mapping[str, Any] | Iterable[str] | None = None,
              stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
              output_interval: float | None = None, record: list[str] | None = None,
              fmu_dirs: Iterable[os.PathLike] | None = None,
              seeds: int | Iterable[int] | None = None, seed_start: int = 1,
              points: list[Mapping[str, Any]] | None = None, reference: bool = False,
              reference_rhs: str = "python", results_format: str = "parquet", executor: str = "process", scheduler: str | None = None,
              on_start: Callable[[int], None] | None = None,
              progress: Callable[[dict], None] | None = None,
              control: Mapping[str, Any] | None = None,
              resume: bool = False, isolate: bool = False) -> list[dict]:
    """Run every point of a grid, once per case of the scenario; return one summary row per run.

    The grid is the scenario's ``[sweep] grid``, with the keys of ``grid`` replacing or extending
    it, or ``points``. Every point is validated before the first one runs. The summaries
    (``write_summary``) are written into ``out_dir`` also when the sweep is interrupted.

    Parameters
    ----------
    scenario : str or os.PathLike
        A shipped scenario name or a scenario path.
    grid : mapping of str to list, optional
        ``{"instance.parameter": [values]}`` added to (or replacing keys of) the scenario's grid.
    out_dir : str or os.PathLike
        Folder of the point folders and the summaries (created).
    workers : int, optional
        Worker processes (default: the number of CPUs; never more than runs to do); 1 runs the
        points in this process (unless ``isolate``).
    parameters : mapping of str to object or iterable of str, optional
        Overrides applied to every point: ``{"i.p": v}`` or ``["i.p=v", ...]`` (``--set``).
    stop_time, step, output_interval : float, optional
        Experiment overrides for every point [s].
    algorithm : str, optional
        Master algorithm override for every point.
    record : list of str, optional
        The outputs to record (``experiment.record``) for every point.
    fmu_dirs : iterable of os.PathLike, optional
        Folders to look for the FMUs in (default: ``system.default_fmu_dirs()``).
    seeds : int or iterable of int, optional
        Monte Carlo: a number N (the seeds ``seed_start .. seed_start + N - 1``) or a list of seeds;
        adds the grid axis ``sensor.seed`` (varying fastest) and the ``statistics`` of the summary
        (``seed_statistics``).
    seed_start : int, optional
        The first seed when ``seeds`` is a number (default 1).
    points : list of mapping, optional
        An explicit list of points ``[{"i.p": v, ...}, ...]`` instead of the grid product (for axes
        that move together); the scenario's grid is then not used.
    reference : bool, optional
        Run the monolithic reference (``orchestrator.analysis.reference``) at each point instead of the
        co-simulation (ideal scenarios only).
    reference_rhs : str, optional
        The reference's right-hand side: ``"python"`` (default), ``"c"`` (its generated C,
        ``orchestrator.analysis.reference_c``) or ``"auto"`` (the C where it can be built).
    results_format : str, optional
        Each point's time series: ``"parquet"`` (results.parquet, the default) or ``"csv"``.
    executor : str, optional
        ``"process"`` (worker processes of this machine, the default) or ``"dask"`` (a Dask cluster:
        ``scheduler``'s, else a LocalCluster of ``workers`` processes; ``orchestrator.studies.executors``).
    scheduler : str, optional
        Address of a running Dask scheduler (``executor="dask"`` only).
    on_start : callable, optional
        Called with the number of runs once they are validated.
    progress : callable, optional
        Called with each finished row (e.g. to advance a progress bar), resumed ones included.
    control : mapping of str to object, optional
        More experiment overrides for every point: ``tolerance``, ``min_step``, ``max_step``,
        ``corrector_iterations``, ``predictor`` (see ``system.load_system``); None values are ignored.
    resume : bool, optional
        Keep the points of ``out_dir`` that already hold a finished run of the same parameters and
        experiment (``finished_row``), run only the others.
    isolate : bool, optional
        Run every point in a child process even with one worker (with two or more they always
        are, see ``execute``).

    Returns
    -------
    list of dict
        One row per run, in case and grid order: ``index``, ``folder``, ``parameters`` (the
        point), ``case`` (with cases), ``status``, ``error``, ``metrics`` (and ``breakdown`` for a
        failed run).

    Raises
    ------
    ConfigurationError
        Listing every problem of every point, or when there is nothing to sweep.
    """
    if parameters is not None and not isinstance(parameters, Mapping):
        parsed = {}
        for text in parameters:
            instance, variable, value = parse_assignment(text)
            parsed[f"{instance}.{variable}"] = value
        parameters = parsed
    parameters = dict(parameters or {})
    experiment = {k: v for k, v in dict(stop_time=stop_time, step=step, algorithm=algorithm,
                                         output_interval=output_interval, record=record).items()
                  if v is not None}
    # step-size control and predictor-corrector settings (load_system's tolerance, min_step, ...)
    experiment.update({k: v for k, v in (control or {}).items() if v is not None})
    fmu_dirs = [str(d) for d in fmu_dirs] if fmu_dirs is not None else None
    base = load_system(scenario, parameters=parameters, fmu_dirs=fmu_dirs, **experiment)
    seeds = seed_list(seeds, seed_start)
    if points is not None:
        full_grid = {}
        for point in points:
            for key, value in point.items():
                full_grid.setdefault(key, [])
                if value not in full_grid[key]:
                    full_grid[key].append(value)
        points = [dict(p) for p in points]
        if seeds is not None:
            full_grid[SEED_PARAMETER] = seeds
            points = [{**p, SEED_PARAMETER: s} for p in points for s in seeds]
    else:
        full_grid = dict(base.sweep)
        full_grid.update(grid or {})
        if seeds is not None:
            full_grid.pop(SEED_PARAMETER, None)
            full_grid[SEED_PARAMETER] = seeds
        points = grid_points(full_grid) if full_grid else []
    cases = base.sweep_cases or {None: {}}
    if not points:
        if not base.sweep_cases:
            raise ConfigurationError(Problem("nothing to sweep: give --grid instance.parameter=v1,v2,...,"
                                             " --seeds N or a [sweep] grid in the scenario", base.file))
        points = [{}]
    problems = []
    expected = []       # the parameter values and experiment of every run, to recognise it on --resume
    for case_parameters in cases.values():
        for point in points:
            try:
                system = load_system(base.file, parameters={**case_parameters, **parameters, **point},
                                     fmu_dirs=fmu_dirs, **experiment)
                expected.append(_run_identity(system, reference))
            except ConfigurationError as exc:
                problems += [p for p in exc.problems if p not in problems]
    if problems:
        raise ConfigurationError(problems, base.file)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    level = logging.getLogger().getEffectiveLevel()
    tasks = []
    for case, case_parameters in cases.items():
        for index, point in enumerate(points):
            folder = point_folder(index, point)
            if case is not None:
                folder = f"{case}/{folder}"
            tasks.append(dict(index=len(tasks), folder=folder, point=point, case=case, scenario=str(base.file),
                              overrides={**case_parameters, **parameters, **point}, experiment=experiment,
                              fmu_dirs=fmu_dirs, out_dir=str(out / folder), log_level=level,
                              reference=reference, reference_rhs=reference_rhs,
                              results_format=check_format(results_format)))

    if on_start:
        on_start(len(tasks))
    rows: list[dict] = []
    todo = tasks
    if resume:
        todo = []
        for task, identity in zip(tasks, expected):
            row = finished_row(task, identity)
            if row is None:
                todo.append(task)
            else:
                rows.append(row)
                if progress:
                    progress(row)
        log.info("resume: %d of %d runs already finished in %s", len(rows), len(tasks), out)
    workers = max(1, min(workers or os.cpu_count() or 1, max(1, len(todo))))

    def finished(row: dict) -> None:
        rows.append(row)
        if progress:
            progress(row)

    try:
        if check_executor(executor) == "dask":
            for row in run_on_dask(todo, base, workers=workers, scheduler=scheduler):
                finished(row)
        else:
            execute(todo, workers, finished, isolate=isolate)
    finally:
        done = {r["index"] for r in rows}
        rows += [_missing_row(task) for task in tasks if task["index"] not in done]
        rows.sort(key=lambda r: r["index"])
        if base.sweep_cases:
            for case, case_parameters in base.sweep_cases.items():
                case_rows = [dict(r, folder=r["folder"].split("/", 1)[1]) for r in rows if r.get("case") == case]
                write_summary(out / case, base.name, full_grid, case_rows, case=case,
                              case_parameters=case_parameters)
        write_summary(out, base.name, full_grid, rows, cases=base.sweep_cases or None)
    return rows


def execute(tasks: list[dict], workers: int, finished: Callable[[dict], None], isolate: bool = False) -> None:
    """Run the tasks, calling ``finished(row)`` for each as it ends (in any order).

    One worker and not ``isolate``: in this process, one after another. Otherwise each task in
    its own child process (``pool.run_tasks``), ``workers`` at a time: a child that dies
    (killed, segfault) fails only its point, which is run once more and then reported with
    status "crashed"; on an interrupt the queued points are dropped and the running ones
    stopped (their rows say "interrupted").

    Parameters
    ----------
    tasks : list of dict
        The task dicts made by ``run_sweep``.
    workers : int
        Points running at the same time (>= 1).
    finished : callable
        Called with each point's summary row.
    isolate : bool, optional
        Use child processes also with one worker (default False).
    """
    if workers == 1 and not isolate:
        for task in tasks:
            finished(run_point(task))
        return
    from .pool import Crash, Raised, run_tasks

    retried: dict[int, str] = {}

    def on_result(index: int, answer) -> None:
        task = tasks[index]
        if isinstance(answer, Crash):
            again = " (also when run again)" if answer.attempts > 1 else ""
            answer = _task_row(task, status=PointStatus.CRASHED, error=f"{answer.description}{again}")
        elif isinstance(answer, Raised):
            answer = _task_row(task, status=answer.status, error=f"{answer.exception}: {answer.message}"
                               if answer.status == PointStatus.ERROR else answer.message)
        if index in retried:
            answer["retried_after"] = retried[index]     # the first attempt's end
        finished(answer)

    def on_retry(index: int, crash) -> None:
        retried[index] = crash.description
        log.warning("%s: %s; running it again", tasks[index]["folder"], crash.description)

    run_tasks(run_point, tasks, workers=workers, retries=1, on_result=on_result, on_retry=on_retry,
              fork_server=True)


def _task_row(task: dict, *, status: PointStatus, error: str | None, metrics: dict | None = None) -> dict:
    row = {"index": task["index"], "folder": task["folder"], "parameters": task["point"]}
    if task.get("case") is not None:
        row["case"] = task["case"]
    row.update(status=status, error=error, metrics=metrics or {})
    return row


def _missing_row(task: dict) -> dict:
    """The row of a point without an answer when the sweep was interrupted: "interrupted" if its
    folder holds the results of a run stopped part-way, else "not run"."""
    try:
        metrics = json.loads((Path(task["out_dir"]) / "metrics.json").read_text())
    except (OSError, ValueError):
        metrics = None
    if isinstance(metrics, dict) and metrics.get("status") == RunStatus.INTERRUPTED:
        return _task_row(task, status=PointStatus.INTERRUPTED, error=metrics.get("error"))
    return _task_row(task, status=PointStatus.NOT_RUN, error="the sweep was interrupted before this point ran")


def _run_identity(system, reference: bool = False) -> dict:
    """What makes two runs the same run: parameter values and experiment, as metrics.json stores them."""
    exp = system.experiment
    identity = {"parameters": system.parameter_values, "start_time_s": exp.start_time,
                "stop_time_s": exp.stop_time, "step_s": exp.step}
    if not reference:       # the monolithic reference has no algorithm, step control nor FMUs of its own
        identity["experiment_identity"] = experiment_identity(system)
    return jsonable(identity)


def _damaged(folder: Path, metrics: Mapping[str, Any]) -> str | None:
    """Why the folder's results file is not the whole of what metrics.json describes, None if it is."""
    path = results_file(folder)
    if path is None or path.name in PARTIALS:
        return "its results file is missing"
    try:
        time, columns, _ = read_results(path)
    except Exception as exc:       # noqa: BLE001 - any unreadable file is run again
        return f"its {path.name} does not read back ({type(exc).__name__}: {exc})"
    rows = metrics.get("rows")
    if rows is not None and len(time) != rows:
        return f"its {path.name} holds {len(time)} rows, metrics.json says {rows}"
    recorded = (metrics.get("experiment_identity") or {}).get("recorded")
    if recorded is not None and list(columns) != list(recorded):
        return f"its {path.name} has other columns than the run recorded"
    return None


def finished_row(task: dict, identity: Mapping[str, Any]) -> dict | None:
    """The summary row of a point whose folder already holds a finished run (``--resume``), or None.

    Finished: metrics.json (written last, atomically) says "completed", "terminated" (the FMU
    ended it) or "failed" (an FMU failure, not an interruption); its parameter values, start,
    stop time, step and whole experiment (``run_identity.experiment_identity``: algorithm,
    tolerance, output interval, recorded variables, the FMUs' SHA-256) are those of this point;
    and its results file (csv or parquet) reads back whole, with the rows and columns
    metrics.json says. A folder holding a run of other values, or a damaged results file, is
    run again (with a warning).

    Parameters
    ----------
    task : dict
        The point's task (its ``out_dir``, ``index``, ``folder``, ``point``, ``case``).
    identity : mapping of str to object
        The metrics.json entries the finished run must have: ``parameters``, ``start_time_s``,
        ``stop_time_s``, ``step_s``.

    Returns
    -------
    dict or None
    """
    folder = Path(task["out_dir"])
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    finished = (RunStatus.COMPLETED, RunStatus.TERMINATED, RunStatus.FAILED)
    if not isinstance(metrics, dict) or metrics.get("status") not in finished or results_file(folder) is None:
        return None
    if any(metrics.get(key) != value for key, value in identity.items()):
        log.warning("%s: holds a run of other parameters or experiment; running it again", task["folder"])
        return None
    damage = _damaged(folder, metrics)
    if damage:
        log.warning("%s: %s; running it again", task["folder"], damage)
        return None
    if metrics["status"] in (RunStatus.COMPLETED, RunStatus.TERMINATED):
        return _task_row(task, status=PointStatus.COMPLETED, error=None, metrics=metrics)
    row = _task_row(task, status=PointStatus.FAILED, error=metrics.get("error"), metrics=metrics)
    row["breakdown"] = breakdown(metrics)
    return row
