"""Command line: ``python -m orchestrator {run,sweep,robustness,reference,paper,plot,animate,list} ...``
(``--help`` on each).

A thin shell over the library: ``system.load_system``, ``master.run``, ``sweep.run_sweep``,
``plots.plot_run``, ``animate.animate`` and ``realtime.Pacer`` / ``live.open_live_view``.
User mistakes (a bad scenario, a bad ``--set``, an FMU failing mid-run) print one clear
message and exit non-zero, without a traceback; the results recorded up to a failure are
still written.

Exit status: 0 done (also when an FMU ended the simulation itself), 1 the simulation failed
(or nothing to plot), 2 bad configuration or usage (an unusable output folder included),
128 + the signal number when stopped by a signal: 130 SIGINT (Ctrl-C), 143 SIGTERM, 129 SIGHUP
(see docs/reliability.md). ``--debug`` shows the traceback of an unexpected error, which is
otherwise one line.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import signal
import sys
from pathlib import Path

from . import signals
from .preflight import OutputError, check_output_dir
from .system import ConfigurationError, default_fmu_dirs, load_system, shipped_scenarios

EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_INTERRUPTED = 0, 1, 2, 130
ALGORITHM_CHOICES = ("gauss-seidel", "jacobi", "predictor-corrector")
RUNS_DIR = Path("runs")
FORMATS = ("png", "svg", "pdf")
RESULTS_FORMATS = ("csv", "parquet")


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


# --------------------------------------------------------------------------- parser

def _add_experiment_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", metavar="SCENARIO",
                   help="shipped scenario name (see 'list') or path of a scenario TOML file, an SSP 1.0 "
                        "archive (.ssp) or an .ssd file next to the FMUs it names")
    p.add_argument("--stop-time", type=float, metavar="T", help="stop time, s (default: the scenario's)")
    p.add_argument("--step", type=float, metavar="H", help="master step, s (default: the scenario's, else 1e-3)")
    p.add_argument("--algorithm", choices=ALGORITHM_CHOICES,
                   help="master algorithm (default: the scenario's); predictor-corrector is second order "
                        "(docs/master-algorithms.md)")
    p.add_argument("--output-interval", type=float, metavar="DT",
                   help="recording interval, s, a multiple of the step (default: the scenario's)")
    _add_control_options(p)
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE", dest="overrides",
                   help="override a parameter, e.g. --set controller.eps1=0.4 (repeatable)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: runs/<scenario name>/)")
    p.add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    p.add_argument("--no-build", action="store_true",
                   help="do not call build_fmus.ensure_built() before running")
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the project's FMUs: 2 (default) looks up the scenario's FMUs in "
                        "build/fmus, 3 in build/fmus3 (the FMI 3.0 variants, built by build_fmus.py --fmi 3, "
                        "which ensure_built does first unless --no-build; $QUADROTOR_FMU3_DIR replaces that "
                        "folder as $QUADROTOR_FMU_DIR does build/fmus). FMUs found in the scenario's folder or "
                        "in --fmu-dir run as the version they are, so FMI 2.0 and 3.0 FMUs can be mixed")
    p.add_argument("--no-plot", action="store_true", help="do not draw figures after the run")
    p.add_argument("--format", choices=FORMATS, default="png", help="figure format (default: png)")
    p.add_argument("--results-format", choices=RESULTS_FORMATS, metavar="{csv,parquet}",
                   help="file of each run's time series: results.csv or results.parquet (full float64, "
                        "about 4x smaller and 25x faster to write; docs/results-store.md). Default: csv for a single "
                        "run, parquet for the runs of a sweep")


def _add_control_options(p: argparse.ArgumentParser) -> None:
    """Step-size control and the predictor-corrector's settings."""
    p.add_argument("--tolerance", type=float, metavar="TOL",
                   help="step-size control (needs --algorithm predictor-corrector): adapt the step so that each "
                        "step's error estimate, max over the connected outputs of |y_corr - y_pred| / (1 + |y_corr|), "
                        "stays under TOL; the scenario's step is the first step")
    p.add_argument("--min-step", type=float, metavar="H", help="smallest adapted step, s (default: step / 1000)")
    p.add_argument("--max-step", type=float, metavar="H",
                   help="largest adapted step, s (default: the output interval)")
    p.add_argument("--corrector-iterations", type=int, metavar="N",
                   help="predictor-corrector: corrector sweeps per step (default 1, which gives the error "
                        "estimate; 0: the second-order extrapolated predictor alone, one sweep per step; more "
                        "iterate the implicit trapezoidal coupling)")
    p.add_argument("--predictor", choices=("extrapolated", "gauss-seidel"),
                   help="predictor-corrector: the predictor sweep (default extrapolated: inputs held at their "
                        "mean over the step, second order; gauss-seidel: first order)")


def _add_system_options(p: argparse.ArgumentParser, algorithm: bool = True) -> None:
    """The options that make a System (for export-ssp and cross-check)."""
    p.add_argument("scenario", metavar="SCENARIO",
                   help="shipped scenario name (see 'list') or path of a scenario TOML, .ssp or .ssd file")
    p.add_argument("--stop-time", type=float, metavar="T", help="stop time, s (default: the scenario's)")
    p.add_argument("--step", type=float, metavar="H", help="master step, s (default: the scenario's, else 1e-3)")
    if algorithm:
        p.add_argument("--algorithm", choices=ALGORITHM_CHOICES,
                       help="master algorithm (default: the scenario's)")
    p.add_argument("--output-interval", type=float, metavar="DT",
                   help="recording interval, s, a multiple of the step (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE", dest="overrides",
                   help="override a parameter, e.g. --set controller.eps1=0.4 (repeatable)")
    p.add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    p.add_argument("--no-build", action="store_true",
                   help="do not call build_fmus.ensure_built() first")


def _add_executor_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--executor", choices=("process", "dask"), default="process",
                   help="where the runs execute: worker processes of this machine (default) or a Dask cluster "
                        "(a LocalCluster of --workers processes, or the one of --scheduler; the FMUs and the "
                        "scenario are shipped to the workers, see docs/distributed.md)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="join the running dask.distributed cluster of this scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(implies --executor dask)")


def _executor(args) -> dict:
    executor = "dask" if args.scheduler else args.executor
    return dict(executor=executor, scheduler=args.scheduler, results_format=args.results_format or "parquet")


def _float_list(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}'") from None


def _add_seed_options(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("--seeds", type=int, metavar="N", required=required,
                   help="Monte Carlo: run every point under N noise seeds (sensor.seed) and report the mean "
                        "and spread of the metrics" if not required else "noise seeds (sensor.seed) per cell")
    p.add_argument("--seed-start", type=int, default=1, metavar="S",
                   help="first seed; the seeds are S, S+1, ..., S+N-1 (default: 1)")


def _add_global_options(p: argparse.ArgumentParser, default) -> None:
    """-v, -q and --debug: before the command (defaults) or after it (SUPPRESS: only if given)."""
    p.add_argument("-v", "--verbose", action="count", default=0 if default else argparse.SUPPRESS,
                   help="more log output (-vv: FMU debug messages)")
    p.add_argument("-q", "--quiet", action="store_true", default=False if default else argparse.SUPPRESS,
                   help="no progress bars, errors only")
    p.add_argument("--debug", action="store_true", default=False if default else argparse.SUPPRESS,
                   help="show the traceback of an unexpected error (otherwise one line)")


class _Subcommands(argparse._SubParsersAction):
    """Every subcommand also takes -v, -q and --debug (after the command name)."""

    def add_parser(self, name, **kwargs):
        parser = super().add_parser(name, **kwargs)
        _add_global_options(parser, default=False)
        return parser


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m orchestrator",
        description="Co-simulation of the quadrotor FMUs: run scenarios, sweep parameters, plot results.")
    _add_global_options(parser, default=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, action=_Subcommands)

    p = sub.add_parser("run", help="run one scenario",
                       description="Run one scenario and write results.csv (or results.parquet, "
                                   "--results-format), metrics.json and figures/ into the output folder.")
    _add_experiment_options(p)
    p.add_argument("--realtime", action="store_true",
                   help="pace the stepping to real time (times --speed) on a monotonic clock; late steps "
                        "(overruns) are reported on screen and in metrics.json's 'realtime'")
    p.add_argument("--speed", type=float, metavar="X",
                   help="with --realtime or --live: X simulated seconds per wall-clock second (default: 1)")
    p.add_argument("--live", action="store_true",
                   help="show the flight while it runs (implies --realtime): a matplotlib window where a "
                        "display is available, else a status line in the terminal")
    p.add_argument("--isolate", action="store_true",
                   help="fly in a child process, so that an FMU that crashes (segfault) ends in an error "
                        "message instead of taking this process down (the results it recorded are then lost)")
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser("sweep", help="run a scenario over a parameter grid",
                       description="Run a scenario once per point of a parameter grid (the scenario's "
                                   "[sweep] grid and/or --grid options), in parallel worker processes "
                                   "or on a Dask cluster (--executor dask); one subfolder per point (its "
                                   "results.parquet, or results.csv with --results-format csv, and metrics.json) "
                                   "plus summary.parquet, summary.csv and summary.json.")
    _add_experiment_options(p)
    p.add_argument("--grid", action="append", default=[], metavar="INSTANCE.PARAM=V1,V2,...",
                   help="values of one parameter (repeatable; replaces the scenario's values for that key)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: number of CPUs)")
    p.add_argument("--reference", action="store_true",
                   help="run the monolithic reference (see 'reference') at each point instead of the "
                        "co-simulation; ideal scenarios only")
    _add_executor_options(p)
    p.add_argument("--resume", action="store_true",
                   help="complete an interrupted sweep in --out: points whose folder holds a finished run "
                        "(metrics.json status completed or failed, same parameters) are not run again")
    p.add_argument("--isolate", action="store_true",
                   help="run every point in its own child process even with --workers 1 (with 2 or more "
                        "workers they always are)")
    _add_seed_options(p, required=False)
    p.set_defaults(handler=cmd_sweep)

    p = sub.add_parser("robustness", help="map survival and RMS error against velocity/rate noise and eps1",
                       description="Fly the scenario under N noise seeds for every noise scale s and eps1, with "
                                   "noise_v = s * 1.0 m/s and noise_w = s * 5.0 rad/s (the paper's amplitudes at "
                                   "s = 1; p and eta noise as in the scenario). Reports per cell the fraction of "
                                   "seeds that reach the stop time without breakdown and their RMS position "
                                   "error; writes robustness.json, robustness.md and heat maps into the output "
                                   "folder (default: runs/robustness-<scenario>/). Each run records a few "
                                   "columns every 0.05 s unless --output-interval says otherwise.")
    _add_experiment_options(p)
    p.add_argument("--scales", required=True, metavar="S1,S2,...", type=_float_list,
                   help="noise scales s, e.g. 0,0.01,0.03,0.1,0.3,1")
    p.add_argument("--eps1", metavar="E1,E2,...", type=_float_list,
                   help="values of controller.eps1 (default: the scenario's)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: number of CPUs)")
    _add_executor_options(p)
    _add_seed_options(p, required=True)
    p.set_defaults(handler=cmd_robustness)

    p = sub.add_parser("reference", help="monolithic reference of an ideal scenario (scipy solve_ivp)",
                       description="Integrate the scenario's ideal loop (Quadrotor, Controller, Trajectory) "
                                   "as ONE ODE with scipy's solve_ivp (DOP853) at tight tolerance, with the "
                                   "same mathematics as the FMUs, and write it in the run format "
                                   "(results.csv, metrics.json, figures/), so that the co-simulation error "
                                   "can be measured. Default output folder: runs/<scenario>-reference/.")
    _add_experiment_options(p)
    p.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default: 1e-10)")
    p.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (default: 1e-12)")
    p.set_defaults(handler=cmd_reference)

    p = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (.ssp)",
                       description="Write the scenario (with --set overrides and experiment options applied) "
                                   "as an SSP 1.0 archive: SystemStructure.ssd (components, connectors, "
                                   "connections, units, parameter values, default experiment) and the FMUs "
                                   "under resources/. 'run' accepts the archive (or an extracted .ssd) as "
                                   "its SCENARIO.")
    _add_system_options(p)
    p.add_argument("out_path", type=Path, metavar="OUT.ssp", help="archive to write")
    p.add_argument("--parameter-values", choices=("inline", "ssv"), default="inline",
                   help="parameter sets inline in the SSD (default) or as resources/<instance>.ssv files")
    p.set_defaults(handler=cmd_export_ssp)

    p = sub.add_parser("cross-check", help="run a scenario in another FMI master and compare",
                       description="Export the scenario to SSP, run it in another co-simulation master "
                                   "(libcosim, ecos, fmpy.ssp) and in this orchestrator, both Jacobi at the "
                                   "same step, and print the largest position difference; also against a "
                                   "replica of the tool's calling order (see orchestrator.interop).")
    _add_system_options(p, algorithm=False)
    p.add_argument("--tool", choices=("libcosim", "ecos", "fmpy-ssp", "all"), default="all",
                   help="the other master (default: all three)")
    p.add_argument("--no-replica", action="store_true",
                   help="skip the replica of the tool's calling order (plain Jacobi on fmpy)")
    p.add_argument("--keep", type=Path, metavar="DIR", help="keep the exported .ssp in this folder")
    p.set_defaults(handler=cmd_cross_check)

    p = sub.add_parser("plot", help="draw the figures of a run or sweep folder",
                       description="Draw the figures of a results folder (a run's, or a sweep's with "
                                   "summary.json) into its figures/ subfolder.")
    p.add_argument("results_dir", type=Path, metavar="RESULTS_DIR", help="folder written by 'run' or 'sweep'")
    p.add_argument("--format", choices=FORMATS, default="png", help="figure format (default: png)")
    p.set_defaults(handler=cmd_plot)

    p = sub.add_parser("animate", help="animate the flight of one or more run folders (GIF or MP4)",
                       description="Draw the recorded flight of a run folder frame by frame: the quadrotor's "
                                   "body frame with its four arms, the rotor forces (coloured by saturation), "
                                   "the desired point, the trail of the path, the time and ||p~||, in a 3-D "
                                   "view kept to scale. Several folders (e.g. the points of a sweep) are drawn "
                                   "together, one colour each, labelled by their differing parameters. GIF "
                                   "needs only matplotlib and Pillow; MP4 needs ffmpeg (on PATH, or the "
                                   "imageio-ffmpeg package).")
    p.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR",
                   help="folder(s) written by 'run', or the point folders of a 'sweep'")
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="flight.gif or flight.mp4, or frame.png for one still at --to (default: "
                        "RUN_DIR/flight.gif of the first folder)")
    p.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated seconds per second of animation (default: 1)")
    p.add_argument("--fps", type=int, default=10, metavar="N", help="frames per second (default: 10)")
    p.add_argument("--from", type=float, dest="t_from", metavar="T", help="first simulated time, s (default: start)")
    p.add_argument("--to", type=float, dest="t_to", metavar="T", help="last simulated time, s (default: end)")
    p.add_argument("--size", default="640x480", metavar="WxH", help="frame size in pixels (default: 640x480)")
    p.set_defaults(handler=cmd_animate)

    p = sub.add_parser("paper", help="run the paper's Sections 5 and 6 and write one report",
                       description="Run Section 5 (the ideal flight paper-ideal with its monolithic reference, "
                                   "the eps grid paper-ideal-sweep through the reference and co-simulated) and "
                                   "Section 6 (practical-rf and practical-helix, the practical grid "
                                   "practical-sweep, the printed noise of paper-practical-rf/-helix over several "
                                   "seeds, a small robustness map) on the chosen executor, and write every "
                                   "figure and table and report.md (measured numbers and timings) into one "
                                   "folder (default: runs/paper/, runs/paper-quick/ with --quick).")
    p.add_argument("--quick", action="store_true",
                   help="the minutes-long version: 2 s flights and 2 x 2 grids (checks the pipeline; not the "
                        "paper's numbers)")
    p.add_argument("--out", type=Path, metavar="DIR", help="report folder")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: number of CPUs)")
    _add_executor_options(p)
    p.add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    p.add_argument("--no-build", action="store_true", help="do not call build_fmus.ensure_built() first")
    p.add_argument("--format", choices=FORMATS, default="png", help="figure format (default: png)")
    p.set_defaults(handler=cmd_paper, results_format=None)

    p = sub.add_parser("list", help="list the shipped scenarios",
                       description="List the scenarios shipped with the package, with their descriptions.")
    p.set_defaults(handler=cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    level = logging.ERROR if args.quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s")
    with signals.handled():
        try:
            return args.handler(args)
        except (ConfigurationError, OutputError) as exc:
            _error(str(exc))
            return EXIT_CONFIG
        except KeyboardInterrupt as exc:     # SIGINT, SIGTERM, SIGHUP (signals.Interrupted)
            _error(f"interrupted by {signals.signal_name(exc)}")
            return signals.exit_code(exc)
        except Exception as exc:
            if args.debug:
                raise
            _error(f"{args.command} failed: {type(exc).__name__}: {exc} (--debug shows the traceback)")
            return EXIT_FAILED


# --------------------------------------------------------------------------- helpers

def _fmu_dirs(args) -> list[Path]:
    """--fmu-dir folders, then the folder build_fmus.ensure_built() fills, then the defaults
    (of the FMI version ``--fmi``)."""
    fmi = getattr(args, "fmi", 2)
    dirs = list(args.fmu_dir)
    if not args.no_build:
        dirs += _ensure_built(fmi)
    for d in default_fmu_dirs(fmi):
        if d not in dirs:
            dirs.append(d)
    return dirs


def _ensure_built(fmi: int = 2) -> list[Path]:
    try:
        build_fmus = importlib.import_module("build_fmus")
    except ImportError:
        print("note: build_fmus is not importable (install the package to build the FMUs);"
              " using the FMUs as found", file=sys.stderr)
        return []
    try:
        # FMI 2.0: called as before fmi existed (an ensure_built without that argument still works)
        built = build_fmus.ensure_built(fmi=fmi) if fmi != 2 else build_fmus.ensure_built()
    except Exception as exc:
        print(f"warning: building the FMUs failed ({exc}); using the FMUs as found", file=sys.stderr)
        return []
    return sorted({Path(p).parent for p in (built or {}).values()})


def _progress_bar(total: float, quiet: bool, **kwargs):
    from tqdm import tqdm
    return tqdm(total=total, disable=True if quiet else None, dynamic_ncols=True, **kwargs)


def _optional_module(name: str):
    """The module, or None if it does not exist (an import error inside it propagates)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def _plot(out: Path, fmt: str, sweep: bool = False) -> None:
    """Draw figures with orchestrator.plots if it exists; failures are warnings here."""
    name = "plot_sweep" if sweep else "plot_run"
    try:
        plots = _optional_module("orchestrator.plots")
        function = getattr(plots, name, None) if plots is not None else None
        if function is not None:
            return function(out, fmt)
    except Exception as exc:
        print(f"warning: drawing the figures failed ({name}: {exc})", file=sys.stderr)
    return None


def _experiment(args) -> dict:
    values = dict(stop_time=args.stop_time, step=args.step, algorithm=getattr(args, "algorithm", None),
                  output_interval=args.output_interval)
    for key in ("tolerance", "min_step", "max_step", "corrector_iterations", "predictor"):
        if getattr(args, key, None) is not None:
            values[key] = getattr(args, key)
    return values


def _sweep_experiment(args) -> dict:
    values = _experiment(args)
    control = {key: values.pop(key) for key in ("tolerance", "min_step", "max_step", "corrector_iterations",
                                                 "predictor") if key in values}
    return dict(values, control=control)


# --------------------------------------------------------------------------- commands

def _pacing(args, system):
    """(on_step callback or None, Pacer or None, live view or None) of --realtime/--speed/--live."""
    realtime = args.realtime or args.live
    if args.speed is not None and not realtime:
        raise ConfigurationError("--speed needs --realtime (or --live)")
    if not realtime:
        return None, None, None
    from .realtime import Pacer

    try:
        pacer = Pacer(1.0 if args.speed is None else args.speed)
    except ValueError as exc:
        raise ConfigurationError(f"--speed: {exc}") from None
    view = None
    if args.live:
        from .live import open_live_view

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
    from .realtime import add_to_metrics

    try:
        add_to_metrics(out, "realtime", pacer.report())
    except OSError as exc:
        _error(f"cannot add the real-time figures to {out}/metrics.json: {exc.strerror or exc}")
    if not quiet:
        print(pacer.summary())


def cmd_run(args) -> int:
    from tqdm.contrib.logging import logging_redirect_tqdm

    from .master import SimulationError, run
    from .store import use_format

    fmu_dirs = _fmu_dirs(args)
    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=fmu_dirs, **_experiment(args))
    out = check_output_dir(args.out or RUNS_DIR / system.name)
    if args.isolate:
        return _run_isolated(args, system, out)
    exp = system.experiment
    on_step, pacer, view = _pacing(args, system)
    bar = _progress_bar(exp.stop_time - exp.start_time, args.quiet or getattr(view, "terminal", False),
                        unit="s", desc=system.name,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s "
                                   "[{elapsed}<{remaining}]")

    def progress(t: float) -> None:
        signals.raise_pending()
        bar.update(t - exp.start_time - bar.n)

    try:
        with logging_redirect_tqdm(), use_format(args.results_format or "csv"):
            results = run(system, out_dir=out, progress=progress, **({"on_step": on_step} if on_step else {}))
    except SimulationError as exc:
        bar.close()
        _finish_pacing(out, pacer, view, args.quiet)
        if exc.results is None:
            _error(f"simulation stopped: {exc}")
            return EXIT_FAILED
        from .failure import describe_failure

        figures = _plot(out, args.format) if not args.no_plot and len(exc.results.time) > 1 else None
        _error(describe_failure(exc.results, scenario=system.name, out_dir=out, figures=figures))
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        bar.close()
        _finish_pacing(out, pacer, view, args.quiet)
        _error(f"interrupted by {signals.signal_name(exc)}; results so far written to {out}/")
        return signals.exit_code(exc)
    except OSError as exc:
        bar.close()
        if view is not None:
            view.close()
        _error(f"cannot write the results to {out}: {exc.strerror or exc}")
        return EXIT_FAILED
    bar.close()
    _finish_pacing(out, pacer, view, args.quiet)
    if not args.no_plot:
        _plot(out, args.format)
    _summary_line(args, system, results, out)
    return EXIT_OK


def _summary_line(args, system, results, out) -> None:
    m = results.metrics
    speed = m.get("sim_seconds_per_wall_second")
    line = (f"{system.name}: {m['simulated_time_s']:g} s simulated in {m['wall_time_s']:.3g} s"
            + (f" ({speed:.3g} simulated s per wall s)" if speed else ""))
    extras = [f"{key} = {m[key]:.4g}" for key in ("rms_position_error", "final_position_error")
              if isinstance(m.get(key), (int, float))]
    if not args.quiet:
        end = m.get("termination")
        if end:
            print(f"{system.name}: {end['instance']} asked to end the simulation at t = {end['time_s']:.6g} s "
                  f"(stop time {system.experiment.stop_time:g} s); the run ended there normally")
        print(line + (", " + ", ".join(extras) if extras else "") + f"; results in {out}/")


def _run_isolated(args, system, out: Path) -> int:
    """``run --isolate``: the flight in a child process (``isolation.run_in_child``)."""
    from .isolation import ChildDied, run_in_child
    from .master import SimulationError

    try:
        results = run_in_child(system, out)
    except KeyboardInterrupt as exc:      # passed on to the child, which wrote its results so far
        _error(f"interrupted by {signals.signal_name(exc)}; results so far written to {out}/")
        return signals.exit_code(exc)
    except ChildDied as exc:
        _error(f"{system.name}: {exc}")
        return EXIT_FAILED
    except SimulationError as exc:
        from .failure import describe_failure

        if exc.results is None:
            _error(f"simulation stopped: {exc}")
            return EXIT_FAILED
        figures = _plot(out, args.format) if not args.no_plot and len(exc.results.time) > 1 else None
        _error(describe_failure(exc.results, scenario=system.name, out_dir=out, figures=figures))
        return EXIT_FAILED
    if results.metrics.get("status") == "interrupted":      # the child alone got the signal
        name = results.metrics.get("signal", "SIGINT")
        _error(f"the flight was interrupted by {name}; results so far written to {out}/")
        return 128 + int(getattr(signal, name, signal.SIGINT))
    if not args.no_plot:
        _plot(out, args.format)
    _summary_line(args, system, results, out)
    return EXIT_OK


def _check_tolerance(name: str, value: float) -> None:
    if not (value > 0 and value < 1 and value == value):
        raise ConfigurationError(f"{name} must be a number in (0, 1), got {value}")


def cmd_reference(args) -> int:
    from .reference import run_reference
    from .store import use_format

    _check_tolerance("--rtol", args.rtol)
    _check_tolerance("--atol", args.atol)
    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=_fmu_dirs(args), **_experiment(args))
    out = check_output_dir(args.out or RUNS_DIR / f"{system.name}-reference")
    exp = system.experiment
    bar = _progress_bar(exp.stop_time - exp.start_time, args.quiet, unit="s", desc=f"{system.name} (reference)",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s [{elapsed}<{remaining}]")
    try:
        with use_format(args.results_format or "csv"):
            results = run_reference(system, out, rtol=args.rtol, atol=args.atol,
                                    progress=lambda t: bar.update(t - exp.start_time - bar.n))
    except KeyboardInterrupt as exc:
        bar.close()
        _error(f"interrupted by {signals.signal_name(exc)}")
        return signals.exit_code(exc)
    except OSError as exc:
        bar.close()
        _error(f"cannot write the results to {out}: {exc.strerror or exc}")
        return EXIT_FAILED
    bar.close()
    m = results.metrics
    if m["status"] != "completed":
        _error(f"reference stopped at t = {m['failure_time']} s: {m['error']}; results so far written to {out}/")
        return EXIT_FAILED
    if not args.no_plot:
        _plot(out, args.format)
    if not args.quiet:
        print(f"{system.name} (reference): {m['simulated_time_s']:g} s in {m['wall_time_s']:.3g} s, "
              f"{m['rhs_evaluations']} right-hand-side evaluations; results in {out}/")
    return EXIT_OK


def cmd_sweep(args) -> int:
    from .sweep import parse_grid, run_sweep

    fmu_dirs = _fmu_dirs(args)
    grid = parse_grid(args.grid)
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    name = Path(args.scenario).stem
    out = check_output_dir(args.out or RUNS_DIR / name)
    bar = _progress_bar(None, args.quiet, unit="run", desc=name)
    failures = []

    def start(n_points: int) -> None:
        bar.reset(total=n_points)

    def progress(row: dict) -> None:
        bar.update(1)
        if row["status"] != "completed":
            failures.append(row)
            info = row.get("breakdown")
            if info is not None:
                bar.write(f"{row['folder']}: broke down at t = {info['time_s']:.6g} s ({info['condition']},"
                          f" {info['instance']})")
            else:
                bar.write(f"{row['folder']}: {row['status']}: {row['error']}")

    try:
        rows = run_sweep(args.scenario, grid, out_dir=out, workers=args.workers, parameters=args.overrides,
                         fmu_dirs=fmu_dirs, seeds=args.seeds, seed_start=args.seed_start,
                         reference=args.reference, on_start=start, progress=progress, resume=args.resume,
                         isolate=args.isolate, **_executor(args), **_sweep_experiment(args))
    except KeyboardInterrupt as exc:
        bar.close()
        _error(f"interrupted by {signals.signal_name(exc)}; finished points and the summary so far written to "
               f"{out}/ (complete it with --resume)")
        return signals.exit_code(exc)
    finally:
        bar.close()
    if not args.no_plot:
        _plot(out, args.format, sweep=True)
    if not args.quiet:
        if args.seeds is not None:
            from .sweep import seed_statistics, statistics_table

            print(f"Monte Carlo over {args.seeds} seeds ({args.seed_start}..{args.seed_start + args.seeds - 1});"
                  " std = sample standard deviation:")
            print(statistics_table(seed_statistics(rows)))
        print(f"{name}: {len(rows) - len(failures)} of {len(rows)} runs completed;"
              f" summary in {out}/summary.parquet and summary.csv"
              + (f", statistics in {out}/statistics.csv" if args.seeds else ""))
    return EXIT_OK if not failures else EXIT_FAILED


def cmd_robustness(args) -> int:
    from .robustness import run_robustness

    fmu_dirs = _fmu_dirs(args)
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    name = Path(args.scenario).stem
    out = check_output_dir(args.out or RUNS_DIR / f"robustness-{name}")
    bar = _progress_bar(None, args.quiet, unit="run", desc=f"robustness {name}")
    experiment = dict(stop_time=args.stop_time, step=args.step, algorithm=args.algorithm)
    if args.output_interval is not None:
        experiment["output_interval"] = args.output_interval
    try:
        result = run_robustness(args.scenario, scales=args.scales, seeds=args.seeds, seed_start=args.seed_start,
                                eps1=args.eps1, out_dir=out, workers=args.workers, parameters=args.overrides,
                                fmu_dirs=fmu_dirs, fmt=None if args.no_plot else args.format,
                                on_start=lambda n: bar.reset(total=n), progress=lambda row: bar.update(1),
                                **_executor(args), **experiment)
    except KeyboardInterrupt as exc:
        bar.close()
        _error(f"interrupted by {signals.signal_name(exc)}; finished runs written to {out}/")
        return signals.exit_code(exc)
    finally:
        bar.close()
    if not args.quiet:
        print(result["table"])
        print(f"written: {', '.join(result['files'])}")
    return EXIT_OK


def cmd_paper(args) -> int:
    from .paper import run_paper

    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be >= 1, got {args.workers}")
    out = args.out or RUNS_DIR / ("paper-quick" if args.quick else "paper")
    bar = _progress_bar(None, args.quiet, unit="run", desc="paper")
    options = _executor(args)
    options.pop("results_format")
    try:
        report = run_paper(out, quick=args.quick, workers=args.workers, fmu_dirs=_fmu_dirs(args), fmt=args.format,
                           on_start=lambda n: bar.reset(total=n), on_stage=bar.set_description,
                           progress=lambda row: bar.update(1), **options)
    except KeyboardInterrupt:
        bar.close()
        _error(f"interrupted; the stages finished so far are in {out}/ (no report.md)")
        return EXIT_INTERRUPTED
    finally:
        bar.close()
    if not args.quiet:
        print(f"report: {report}")
    return EXIT_OK


def cmd_plot(args) -> int:
    folder = args.results_dir
    from .store import results_file

    is_sweep = (folder / "summary.json").is_file()
    if not is_sweep and results_file(folder) is None:
        _error(f"{folder} holds neither results.csv nor summary.json (nor results.parquet); give a folder"
               " written by 'run' or 'sweep'")
        return EXIT_FAILED
    name = "plot_sweep" if is_sweep else "plot_run"
    try:
        plots = _optional_module("orchestrator.plots")
    except Exception as exc:
        _error(f"cannot load orchestrator.plots: {exc}")
        return EXIT_FAILED
    if plots is None:
        _error("plotting is not available (module orchestrator.plots is missing)")
        return EXIT_FAILED
    function = getattr(plots, name, None)
    if function is None:
        _error(f"orchestrator.plots has no {name}()")
        return EXIT_FAILED
    try:
        written = function(folder, args.format)
    except Exception as exc:
        _error(f"{name}({folder}) failed: {exc}")
        return EXIT_FAILED
    if written:
        print(f"figures written: {', '.join(str(p) for p in written)}")
    return EXIT_OK


def cmd_animate(args) -> int:
    from .animate import AnimationError, animate, parse_size

    out = args.out or args.run_dirs[0] / "flight.gif"
    try:
        done = animate(args.run_dirs, out, speed=args.speed, fps=args.fps, t_from=args.t_from, t_to=args.t_to,
                       size=parse_size(args.size), progress=not args.quiet)
    except AnimationError as exc:
        _error(str(exc))
        return EXIT_CONFIG
    except OSError as exc:
        _error(f"cannot write {out}: {exc.strerror or exc}")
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
    from .system import scenario_summary

    scenarios = shipped_scenarios()
    if not scenarios:
        print("no shipped scenarios")
        return EXIT_OK
    width = max(len(n) for n in scenarios)
    for name, path in scenarios.items():
        description, points = scenario_summary(path)
        kind = f" [sweep, {points} points]" if points else ""
        print(f"{name:<{width}}  {description}{kind}")
    return EXIT_OK


def cmd_export_ssp(args) -> int:
    from .ssp import export_ssp

    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=_fmu_dirs(args),
                         stop_time=args.stop_time, step=args.step, algorithm=args.algorithm,
                         output_interval=args.output_interval)
    try:
        path = export_ssp(system, args.out_path, parameter_values=args.parameter_values)
    except OSError as exc:
        _error(f"cannot write {args.out_path}: {exc.strerror or exc}")
        return EXIT_FAILED
    if not args.quiet:
        print(f"{system.name}: {len(system.instances)} components, {len(system.connections)} connections,"
              f" {sum(len(i.parameters) + len(i.start_values) for i in system.instances.values())} parameter"
              f" values -> {path} (validates against SSP 1.0)")
    return EXIT_OK


def cmd_cross_check(args) -> int:
    from .interop import TOOLS, ToolError, ToolUnavailable, cross_check
    from .master import SimulationError

    system = load_system(args.scenario, parameters=args.overrides, fmu_dirs=_fmu_dirs(args),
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
            _error(f"{tool}: not available: {exc}")
            status = EXIT_FAILED
            continue
        except (ToolError, SimulationError) as exc:
            _error(f"{tool}: {exc}")
            status = EXIT_FAILED
            continue
        print(result.summary())
    return status
