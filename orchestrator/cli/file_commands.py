"""The ``plot``, ``animate``, ``list``, ``export-ssp`` and ``cross-check`` commands."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..system.preflight import check_output_dir
from ..system import load_system, shipped_scenarios
from .common import EXIT_CONFIG, EXIT_FAILED, EXIT_OK, RUNS_DIR, fmu_folders, optional_module, print_error

__all__ = ["cmd_plot", "cmd_animate", "cmd_list", "cmd_export_ssp", "cmd_cross_check"]


def cmd_plot(args) -> int:
    """``plot``: draw the figures of a run or sweep folder.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``plot`` (see ``plot --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).
    """
    folder = args.results_dir
    from ..results.store import results_file

    is_sweep = (folder / "summary.json").is_file()
    if not is_sweep and results_file(folder) is None:
        print_error(f"{folder} holds neither results.csv nor summary.json (nor results.parquet); give a folder"
               " written by 'run' or 'sweep'")
        return EXIT_CONFIG
    if not is_sweep:
        problem = _unplottable(results_file(folder))
        if problem:
            print_error(problem)
            return EXIT_FAILED
    name = "plot_sweep" if is_sweep else "plot_run"
    try:
        plots = optional_module("orchestrator.views.plots")
    except Exception as exc:
        print_error(f"cannot load orchestrator.views.plots: {exc}")
        return EXIT_FAILED
    if plots is None:
        print_error("plotting is not available (module orchestrator.views.plots is missing)")
        return EXIT_FAILED
    function = getattr(plots, name, None)
    if function is None:
        print_error(f"orchestrator.views.plots has no {name}()")
        return EXIT_FAILED
    try:
        written = function(folder, args.format)
    except Exception as exc:
        print_error(f"{name}({folder}) failed: {exc}")
        return EXIT_FAILED
    if written:
        print(f"figures written: {', '.join(str(p) for p in written)}")
    return EXIT_OK


def _unplottable(path) -> str | None:
    """Why the run's results file cannot be drawn (no rows, no finite value), None if it can; a
    warning on stderr for some non-finite values (they are left out of the figures)."""
    from ..results.store import read_results

    try:
        time, columns, data = read_results(path)
    except (OSError, ValueError) as exc:
        return f"{path}: cannot be read: {exc}"
    if len(time) == 0:
        return f"{path}: no rows to plot (the run recorded nothing)"
    finite = np.isfinite(data)
    if not finite.any() or not np.isfinite(time).all():
        return f"{path}: no finite value to plot ({len(time)} rows, all NaN or infinite)"
    bad = [c for c, ok in zip(columns, finite.all(axis=0)) if not ok]
    if bad:
        first = float(time[np.flatnonzero(~finite.all(axis=1))[0]])
        print_error(f"{path}: {len(bad)} column(s) hold NaN or infinite values ({', '.join(bad[:4])}"
                    f"{', ...' if len(bad) > 4 else ''}), from t = {first:g} s; they are left out of the figures")
    return None


#: ``animate`` without --from/--to draws at most the first this many simulated seconds
DEFAULT_SPAN = 15.0


def _default_end(run_dir: Path, quiet: bool) -> float | None:
    """The end of ``animate``'s default span: the first ``DEFAULT_SPAN`` s of a longer run (said
    in one line), else None (the whole run)."""
    from ..results.store import read_results

    try:
        time = read_results(run_dir, columns=[])[0]
    except (OSError, ValueError):
        return None                  # animate reports the folder itself
    if not len(time) or time[-1] - time[0] <= DEFAULT_SPAN:
        return None
    if not quiet:
        print(f"note: animating the first {DEFAULT_SPAN:g} s of the {time[-1] - time[0]:g} s run "
              f"(--from/--to choose another span)")
    return float(time[0] + DEFAULT_SPAN)


def cmd_animate(args) -> int:
    """``animate``: write the animation (GIF, MP4) or a still (PNG) of run folders.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``animate`` (see ``animate --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).
    """
    from ..views.animate import AnimationError, animate, parse_size

    out = args.out or args.run_dirs[0] / "flight.gif"
    t_to = args.t_to
    if args.t_from is None and t_to is None and Path(out).suffix.lower() != ".png":
        t_to = _default_end(args.run_dirs[0], args.quiet)
    try:
        done = animate(args.run_dirs, out, speed=args.speed, fps=args.fps, t_from=args.t_from, t_to=t_to,
                       size=parse_size(args.size), progress=not args.quiet)
    except AnimationError as exc:
        print_error(str(exc))
        return EXIT_CONFIG
    except OSError as exc:
        print_error(f"cannot write {out}: {exc.strerror or exc}")
        return EXIT_FAILED
    if not args.quiet:
        size = f"{done['size'][0]}x{done['size'][1]} px"
        if done["path"].suffix.lower() == ".png":
            print(f"{done['path']}: the frame at t = {done['t_to']:g} s (trail from {done['t_from']:g} s), {size}")
        else:
            print(f"{done['path']}: {done['frames']} frames at {done['fps']} fps, {done['t_from']:g} to "
                  f"{done['t_to']:g} s at x{done['speed']:g}, {size}")
    return EXIT_OK


def cmd_list(args) -> int:
    """``list``: print the shipped scenarios with their descriptions.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``list`` (see ``list --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).
    """
    from ..system import scenario_summary

    scenarios = shipped_scenarios()
    if not scenarios:
        print("no shipped scenarios")
        return EXIT_OK
    width = max(len(n) for n in scenarios)
    for name, path in scenarios.items():
        description, points = scenario_summary(path)
        note = f" [sweep, {points} points]" if points else ""
        print(f"{name:<{width}}  {description}{note}")
    return EXIT_OK


def cmd_export_ssp(args) -> int:
    """``export-ssp``: write a scenario as an SSP 1.0 archive (default: runs/<scenario name>.ssp).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``export-ssp`` (see ``export-ssp --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    from ..ssp import export_ssp

    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=fmu_folders(args),
                         stop_time=args.stop_time, step=args.step, algorithm=args.algorithm,
                         output_interval=args.output_interval)
    out_path = args.out_path if args.out_path is not None else RUNS_DIR / f"{system.name}.ssp"
    try:
        path = export_ssp(system, out_path, parameter_values=args.parameter_values)
    except OSError as exc:
        print_error(f"cannot write {out_path}: {exc.strerror or exc}")
        return EXIT_FAILED
    if not args.quiet:
        print(f"{system.name}: {len(system.instances)} instances, {len(system.connections)} connections,"
              f" {sum(len(i.parameters) + len(i.start_values) for i in system.instances.values())} parameter"
              f" values -> {path} (validates against SSP 1.0)")
    return EXIT_OK


def cmd_cross_check(args) -> int:
    """``cross-check``: run a scenario in other FMI masters and in this one, and compare.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``cross-check`` (see ``cross-check --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    from ..studies.interop import TOOLS, ToolError, ToolUnavailable, cross_check
    from ..master.runner import SimulationError

    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=fmu_folders(args),
                         stop_time=args.stop_time, step=args.step, algorithm="jacobi",
                         output_interval=args.output_interval)
    if args.keep is not None:
        check_output_dir(args.keep, "--keep")
    tools = TOOLS if args.tool == "all" else (args.tool,)
    status = EXIT_OK
    for tool in tools:
        try:
            result = cross_check(system, tool, replica=not args.no_replica, work_dir=args.keep)
        except ToolUnavailable as exc:
            print_error(f"{tool}: not available: {exc}")
            status = EXIT_FAILED
            continue
        except (ToolError, SimulationError) as exc:
            print_error(f"{tool}: {exc}")
            status = EXIT_FAILED
            continue
        print(result.summary())
    return status


