"""The ``sweep``, ``robustness`` and ``paper`` commands: many flights, on worker processes or Dask."""
from __future__ import annotations

from pathlib import Path

from ..core import signals
from ..studies.executors import require_dask
from ..system.preflight import check_output_dir
from ..core.status import RunStatus
from ..system import ConfigurationError
from .common import (EXIT_FAILED, EXIT_OK, RUNS_DIR, fmu_folders, plot_figures, print_error,
                     progress_bar, sweep_experiment_options, watch_output)

__all__ = ["cmd_sweep", "cmd_robustness", "cmd_paper"]


def _executor(args) -> dict:
    executor = "dask" if args.scheduler else args.executor
    if executor == "dask":
        require_dask()
        if getattr(args, "dashboard", None):
            from ..studies.executors import expose_dashboard

            expose_dashboard(args.dashboard)
    return dict(executor=executor, scheduler=args.scheduler, results_format=args.results_format or "parquet")


def cmd_sweep(args) -> int:
    """``sweep``: run a scenario over a parameter grid.

    Each failed point is reported on a line of its own, but with ``-q`` only one error line at
    the end says how many failed.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``sweep`` (see ``sweep --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    from ..studies.sweep import parse_grid, run_sweep

    fmu_dirs = fmu_folders(args)
    grid = parse_grid(args.grid)
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    name = Path(args.scenario).stem
    executor = _executor(args)
    out = check_output_dir(args.out or RUNS_DIR / name)
    if not args.resume:
        watch_output(args, out, sweep=True)
    bar = progress_bar(None, args.quiet, unit="run", desc=name)
    failures = []

    def start(n_points: int) -> None:
        bar.reset(total=n_points)

    def progress(row: dict) -> None:
        bar.update(1)
        if row["status"] != RunStatus.COMPLETED:
            failures.append(row)
            if args.quiet:           # -q: no line per point; one error line at the end
                return
            info = row.get("breakdown")
            if info is not None:
                bar.write(f"{row['folder']}: broke down at t = {info['time_s']:.6g} s ({info['condition']},"
                          f" {info['instance']})")
            else:
                bar.write(f"{row['folder']}: {row['status']}: {row['error']}")

    try:
        rows = run_sweep(args.scenario, grid, out_dir=out, workers=args.workers, parameters=args.overrides,
                         fmu_dirs=fmu_dirs, seeds=args.seeds, seed_start=args.seed_start,
                         reference=args.reference, reference_rhs=args.rhs, on_start=start, progress=progress, resume=args.resume,
                         isolate=args.isolate, **executor, **sweep_experiment_options(args))
    except KeyboardInterrupt as exc:
        bar.close()
        print_error(f"interrupted by {signals.signal_name(exc)}; finished points and the summary so far written to "
               f"{out}/ (complete it with --resume)")
        return signals.exit_code(exc)
    finally:
        bar.close()
    if not args.no_plot:
        plot_figures(out, args.format, sweep=True)
    if args.quiet and failures:
        print_error(f"{name}: {len(failures)} of {len(rows)} runs did not complete; see {out}/summary.csv")
    if not args.quiet:
        if args.seeds is not None:
            from ..studies.sweep import seed_statistics, statistics_table

            print(f"Monte Carlo over {args.seeds} seeds ({args.seed_start}..{args.seed_start + args.seeds - 1});"
                  " std = sample standard deviation:")
            print(statistics_table(seed_statistics(rows)))
        print(f"{name}: {len(rows) - len(failures)} of {len(rows)} runs completed;"
              f" summary in {out}/summary.parquet and summary.csv"
              + (f", statistics in {out}/statistics.csv" if args.seeds else ""))
    return EXIT_OK if not failures else EXIT_FAILED


def cmd_robustness(args) -> int:
    """``robustness``: map survival and RMS error against the noise scale and eps1.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``robustness`` (see ``robustness --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    from ..studies.robustness import run_robustness

    fmu_dirs = fmu_folders(args)
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    name = Path(args.scenario).stem
    executor = _executor(args)
    out = check_output_dir(args.out or RUNS_DIR / f"{name}-robustness")
    watch_output(args, out, sweep=True)
    bar = progress_bar(None, args.quiet, unit="run", desc=f"robustness {name}")
    experiment = dict(stop_time=args.stop_time, step=args.step, algorithm=args.algorithm)
    if args.output_interval is not None:
        experiment["output_interval"] = args.output_interval
    try:
        result = run_robustness(args.scenario, scales=args.scales, seeds=args.seeds, seed_start=args.seed_start,
                                eps1=args.eps1, out_dir=out, workers=args.workers, parameters=args.overrides,
                                fmu_dirs=fmu_dirs, fmt=None if args.no_plot else args.format,
                                on_start=lambda n: bar.reset(total=n), progress=lambda row: bar.update(1),
                                **executor, **experiment)
    except KeyboardInterrupt as exc:
        bar.close()
        print_error(f"interrupted by {signals.signal_name(exc)}; finished runs written to {out}/")
        return signals.exit_code(exc)
    finally:
        bar.close()
    if not args.quiet:
        print(result["table"])
        print(f"written: {', '.join(result['files'])}")
    return EXIT_OK


def cmd_paper(args) -> int:
    """``paper``: run the paper's Sections 5 and 6 and write one report.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``paper`` (see ``paper --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    from ..fmubuild import default_folder
    from ..studies.paper import NATIVE_GRID_STEP, run_paper

    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    if args.grid_step is not None and not args.grid_step > 0:
        raise ConfigurationError(f"--grid-step must be > 0 s, got {args.grid_step}")
    out = check_output_dir(args.out or RUNS_DIR / ("paper-quick" if args.quick else "paper"))
    watch_output(args, out, sweep=True)
    bar = progress_bar(None, args.quiet, unit="run", desc="paper")
    options = _executor(args)
    options.pop("results_format")
    try:
        fmu_dirs = fmu_folders(args)
        # the references evaluate the generated C of the model where the native FMUs fly
        native = default_folder(getattr(args, "fmi", 2), native=True) in fmu_dirs
        grid_step = args.grid_step if args.grid_step is not None else (NATIVE_GRID_STEP if native else None)
        report = run_paper(out, quick=args.quick, workers=args.workers, fmu_dirs=fmu_dirs, fmt=args.format,
                           grid_step=grid_step,
                           reference_rhs="auto" if native else "python",
                           resume=args.resume,
                           on_start=lambda n: bar.reset(total=n), on_stage=bar.set_description,
                           progress=lambda row: bar.update(1), **options)
    except KeyboardInterrupt as exc:
        bar.close()
        print_error(f"interrupted by {signals.signal_name(exc)}; the stages finished so far are in {out}/ "
                    f"(no report.md; complete it with --resume)")
        return signals.exit_code(exc)
    finally:
        bar.close()
    if not args.quiet:
        print(f"report: {report}")
    return EXIT_OK


