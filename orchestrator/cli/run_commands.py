"""The ``run`` and ``reference`` commands: one flight, co-simulated or integrated monolithically."""
from __future__ import annotations

import signal
import sys
from pathlib import Path

from ..core import signals
from ..core.outlock import LOCK_NAME
from ..system.preflight import check_output_dir
from ..core.status import RunStatus
from ..system import ConfigurationError, load_system
from .compare_command import matching_run_line
from .common import (EXIT_FAILED, EXIT_OK, RUNS_DIR, experiment_options, fmu_folders, plot_figures, print_error,
                     progress_bar, watch_output)

__all__ = ["cmd_run", "cmd_reference"]


def _pacing(args, system):
    """(on_step callback or None, Pacer or None, live view or None) of --realtime/--speed/--live."""
    realtime = args.realtime or args.live
    if args.speed is not None and not realtime:
        raise ConfigurationError("--speed needs --realtime (or --live)")
    if not realtime:
        return None, None, None
    from ..views.realtime import Pacer

    try:
        pacer = Pacer(1.0 if args.speed is None else args.speed)
    except ValueError as exc:
        raise ConfigurationError(f"--speed: {exc}") from None
    view = None
    if args.live:
        from ..views.live import open_live_view

        view = open_live_view(system, pacer)

    def on_step(t: float, master) -> None:
        if view is not None:         # first: opening the window at t_0 is not counted as lateness
            view.update(t, master)
        pacer(t)

    return on_step, pacer, view


def _finish_pacing(out: Path, pacer, view, quiet: bool) -> None:
    """Close the live view; add the pacing figures to metrics.json and say them."""
    if view is not None:
        view.close()
    if pacer is None:
        return
    from ..views.realtime import add_to_metrics

    try:
        add_to_metrics(out, "realtime", pacer.report())
    except OSError as exc:
        print_error(f"cannot add the real-time figures to {out}/metrics.json: {exc.strerror or exc}")
    if not quiet:
        print(pacer.summary())


def cmd_run(args) -> int:
    """``run``: fly one scenario, write its results and figures, print a summary line.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``run`` (see ``run --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    fmu_dirs = fmu_folders(args)
    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=fmu_dirs, **experiment_options(args))
    out = check_output_dir(args.out or RUNS_DIR / system.name)
    watch_output(args, out)
    return _run_isolated(args, system, out) if args.isolate else _fly(args, system, out)


def _fly(args, system, out: Path) -> int:
    """``run`` in this process: the flight, its figures and the summary line."""
    from tqdm.contrib.logging import logging_redirect_tqdm

    from ..master.runner import SimulationError, run
    from ..results.store import use_format

    exp = system.experiment
    on_step, pacer, view = _pacing(args, system)
    bar = progress_bar(exp.stop_time - exp.start_time, args.quiet or getattr(view, "terminal", False),
                        unit="s", desc=system.name,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s "
                                   "[{elapsed}<{remaining}]")

    def progress(t: float) -> None:
        signals.raise_pending()
        bar.update(t - exp.start_time - bar.n)

    try:
        with logging_redirect_tqdm(), use_format(args.results_format or "csv"):
            results = run(system, out_dir=out, progress=progress, loop=args.loop,
                          **({"on_step": on_step} if on_step else {}))
    except (SimulationError, KeyboardInterrupt) as exc:
        bar.close()
        _finish_pacing(out, pacer, view, args.quiet)
        return _stopped(args, system, out, exc)
    except OSError as exc:
        bar.close()
        if view is not None:
            view.close()
        print_error(f"cannot write the results to {out}: {exc.strerror or exc}")
        return EXIT_FAILED
    bar.close()
    _finish_pacing(out, pacer, view, args.quiet)
    if not args.no_plot:
        plot_figures(out, args.format)
    _summary_line(args, system, results, out)
    return EXIT_OK


def _summary_line(args, system, results, out) -> None:
    m = results.metrics
    speed = m.get("sim_seconds_per_wall_second")
    line = (f"{system.name}: {m['simulated_time_s']:g} s simulated in {m['wall_time_s']:.3g} s"
            + (f" ({speed:.3g} simulated s per wall s)" if speed else ""))
    extras = [f"{label} {m[key]:.4g} m" for key, label in (("rms_position_error", "RMS position error"),
                                                           ("final_position_error", "final position error"))
              if isinstance(m.get(key), (int, float))]
    if not args.quiet:
        end = m.get("termination")
        if end:
            print(f"{system.name}: {end['instance']} asked to end the simulation at t = {end['time_s']:.6g} s "
                  f"(stop time {system.experiment.stop_time:g} s); the run ended there normally")
        print(line + (", " + ", ".join(extras) if extras else "") + f"; results in {out}/")
        if args.verbose:
            print(_details(m, results, out))


def _details(m: dict, results, out: Path) -> str:
    """What ``-v`` adds to ``run``'s summary: the scheme, the recording and the files written."""
    step = m.get("step_s")
    lines = [f"  master: {m.get('algorithm')}, step {step:g} s, {m.get('master_steps')} steps, "
             f"stepping order {' -> '.join(m.get('step_order') or [])}" if step else f"  master: {m.get('algorithm')}",
             f"  recorded: {len(results.time)} samples of {len(results.columns)} variables; "
             f"FMU warnings: {m.get('fmu_warnings', 0)}"]
    for key, label in (("rms_position_error_window", "RMS position error over the window"),
                       ("max_force", "largest rotor force"), ("min_thrust", "smallest thrust")):
        if isinstance(m.get(key), (int, float)):
            lines.append(f"  {label}: {m[key]:.4g} {'m' if 'position' in key else 'N'}")
    # the folder's lock (core.outlock) is held while the command runs: it is not a file the run wrote
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != LOCK_NAME)
    lines.append(f"  files: {', '.join(files)}")
    return "\n".join(lines)


def _stopped(args, system, out: Path, exc: BaseException) -> int:
    """How a flight that did not complete ends, the same for ``run``, ``run --isolate`` and
    ``reference``: an FMU failure's paragraph (and the figures of the rows so far), or an
    interrupt's line; the exit status (1, or 128 + the signal number)."""
    if isinstance(exc, KeyboardInterrupt):
        print_error(f"interrupted by {signals.signal_name(exc)}; results so far written to {out}/")
        return signals.exit_code(exc)
    if exc.results is None:
        print_error(f"simulation stopped: {exc}")
        return EXIT_FAILED
    from ..master.failure import describe_failure

    figures = plot_figures(out, args.format) if not args.no_plot and len(exc.results.time) > 1 else None
    print_error(describe_failure(exc.results, scenario=system.name, out_dir=out, figures=figures))
    return EXIT_FAILED


def _run_isolated(args, system, out: Path) -> int:
    """``run --isolate``: the flight in a child process (``isolation.run_in_child``)."""
    from ..studies.isolation import ChildDied, run_in_child
    from ..master.runner import SimulationError

    try:
        results = run_in_child(system, out, loop=args.loop)
    except (SimulationError, KeyboardInterrupt) as exc:    # a signal is passed on to the child, which wrote
        return _stopped(args, system, out, exc)            # its results so far
    except ChildDied as exc:
        print_error(f"{system.name}: {exc}")
        return EXIT_FAILED
    if results.metrics.get("status") == RunStatus.INTERRUPTED:      # the child alone got the signal
        name = results.metrics.get("signal", "SIGINT")
        return _stopped(args, system, out, signals.Interrupted(getattr(signal, name, signal.SIGINT)))
    if not args.no_plot:
        plot_figures(out, args.format)
    _summary_line(args, system, results, out)
    return EXIT_OK


def _check_tolerance(name: str, value: float) -> None:
    if not (value > 0 and value < 1 and value == value):
        raise ConfigurationError(f"{name} must be a number in (0, 1), got {value}")


def cmd_reference(args) -> int:
    """``reference``: integrate a scenario's ideal loop monolithically and write it as a run.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line of ``reference`` (see ``reference --help``).

    Returns
    -------
    int
        The exit status (``orchestrator.cli.common.EXIT_*``).

    Raises
    ------
    orchestrator.system.ConfigurationError
        A bad scenario, option or ``--set`` (``main`` prints it and exits with status 2).
    """
    _check_tolerance("--rtol", args.rtol)
    _check_tolerance("--atol", args.atol)
    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=fmu_folders(args),
                         **experiment_options(args))
    out = check_output_dir(args.out or RUNS_DIR / f"{system.name}-reference")
    watch_output(args, out)
    return _integrate(args, system, out)


def _integrate(args, system, out: Path) -> int:
    """``reference`` after its checks: the solve, its figures and the summary lines."""
    from ..analysis.reference import run_reference
    from ..analysis.reference_c import ReferenceCUnavailable
    from ..results.store import use_format

    exp = system.experiment
    bar = progress_bar(exp.stop_time - exp.start_time, args.quiet, unit="s", desc=f"{system.name} (reference)",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}]")
    try:
        with use_format(args.results_format or "csv"):
            results = run_reference(system, out, rtol=args.rtol, atol=args.atol, rhs=args.rhs,
                                    progress=lambda t: bar.update(t - exp.start_time - bar.n))
    except KeyboardInterrupt as exc:
        bar.close()
        return _stopped(args, system, out, exc)
    except ReferenceCUnavailable as exc:
        bar.close()
        raise ConfigurationError(f"--rhs c: {exc}") from None
    except OSError as exc:
        bar.close()
        print_error(f"cannot write the results to {out}: {exc.strerror or exc}")
        return EXIT_FAILED
    bar.close()
    m = results.metrics
    if m.get("rhs_note") and not args.quiet:
        print(f"note: {m['rhs_note']}; the Python right-hand side ran", file=sys.stderr)
    if m["status"] != RunStatus.COMPLETED:
        print_error(f"reference stopped at t = {m['failure_time']} s: {m['error']}; results so far written to {out}/")
        return EXIT_FAILED
    if not args.no_plot:
        plot_figures(out, args.format)
    if not args.quiet:
        print(f"{system.name} (reference): {m['simulated_time_s']:g} s in {m['wall_time_s']:.3g} s, "
              f"{m['rhs_evaluations']} right-hand-side evaluations ({m['rhs']}); results in {out}/")
        line = matching_run_line(out, system)
        if line:
            print(line)
    return EXIT_OK


