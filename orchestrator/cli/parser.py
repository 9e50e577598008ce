"""The argument parser of ``python -m orchestrator``: global options, one subparser per command."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..views.plots import FORMATS as FIGURE_FORMATS
from ..results.store import FORMATS as RESULTS_FORMATS
from ..system import ALGORITHMS
from .compare_command import cmd_compare
from .file_commands import cmd_animate, cmd_cross_check, cmd_export_ssp, cmd_list, cmd_plot
from .run_commands import cmd_reference, cmd_run
from .sweep_commands import cmd_paper, cmd_robustness, cmd_sweep

__all__ = ["build_parser"]


GROUPS = ("experiment", "algorithm", "execution", "output", "pacing", "debugging")


def _add_experiment_options(p: argparse.ArgumentParser, out_default: str = "runs/<scenario name>/",
                            algorithm: bool = True) -> None:
    """The options of the commands that fly a scenario (run, sweep, robustness, reference).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser (a ``_Parser``, whose ``group`` gives its argument groups).
    out_default : str
        The default output folder the command uses, as ``--help`` names it.
    algorithm : bool, optional
        Offer the master algorithm, its step-size control and ``--native`` (not for a monolithic
        solve, which flies no FMU).
    """
    p.add_argument("scenario", metavar="SCENARIO",
                   help="shipped scenario name (see 'list') or path of a scenario TOML file, an SSP 1.0 "
                        "archive (.ssp) or an .ssd file next to the FMUs it names")
    g = p.group("experiment")
    g.add_argument("--stop-time", type=float, metavar="T", help="stop time, s (default: the scenario's)")
    if algorithm:
        g.add_argument("--step", type=float, metavar="H",
                       help="master step, s (default: the scenario's, else 1e-3)")
    else:
        g.add_argument("--step", type=float, metavar="H",
                       help="recording interval when --output-interval is not given, s (default: the "
                            "scenario's step)")
    g.add_argument("--output-interval", type=float, metavar="DT",
                   help="recording interval, s, a multiple of the step (default: the scenario's)")
    g.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE", dest="overrides",
                   help="override a parameter, e.g. --set controller.eps1=0.4 (repeatable)")
    g.add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    g.add_argument("--no-build", action="store_true",
                   help="do not call build_fmus.ensure_built() before running")
    if algorithm:                      # a monolithic solve flies no FMU
        _add_native_option(g)
    g.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="FMI version of the project's FMUs: 2 (default) looks up the scenario's FMUs in "
                        "build/fmus, 3 in build/fmus3 (the FMI 3.0 variants, built by build_fmus.py --fmi 3, "
                        "which ensure_built does first unless --no-build; $QUADROTOR_FMU3_DIR replaces that "
                        "folder as $QUADROTOR_FMU_DIR does build/fmus). FMUs found in the scenario's folder or "
                        "in --fmu-dir run as the version they are, so FMI 2.0 and 3.0 FMUs can be mixed")
    if algorithm:
        p.group("algorithm").add_argument(
            "--algorithm", choices=ALGORITHMS,
            help="master algorithm (default: the scenario's); predictor-corrector is second order "
                 "(docs/master-algorithms.md)")
        _add_control_options(p.group("algorithm"))
    g = p.group("output")
    g.add_argument("--out", type=Path, metavar="DIR",
                   help=f"output folder (default: {out_default}); the files of an earlier run there that this run "
                        "does not write again are removed at its end, other files are left alone")
    g.add_argument("--no-plot", action="store_true", help="do not draw figures after the run")
    g.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="figure format (default: png)")
    g.add_argument("--results-format", choices=RESULTS_FORMATS, metavar="{csv,parquet}",
                   help="file of each run's time series: results.csv or results.parquet (full float64, "
                        "about 4x smaller and 25x faster to write; docs/results-store.md). Default: csv for a single "
                        "run, parquet for the runs of a sweep")


def _add_control_options(p) -> None:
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
        p.add_argument("--algorithm", choices=ALGORITHMS,
                       help="master algorithm (default: the scenario's)")
    p.add_argument("--output-interval", type=float, metavar="DT",
                   help="recording interval, s, a multiple of the step (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="INSTANCE.PARAM=VALUE", dest="overrides",
                   help="override a parameter, e.g. --set controller.eps1=0.4 (repeatable)")
    p.add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    p.add_argument("--no-build", action="store_true",
                   help="do not call build_fmus.ensure_built() first")
    _add_native_option(p)


def _add_rhs_option(p) -> None:
    p.add_argument("--rhs", choices=("auto", "c", "python"), default="auto",
                   help="how the monolithic reference runs: c, its right-hand side generated from the model "
                        "as C (the native FMUs' generator, bit-equal to the Python) and stepped by scipy's DOP853 "
                        "written in C (the same steps to rounding, 40-85x faster), compiled at first use into "
                        "build/reference/; python, the Python right-hand side stepped by scipy; or auto "
                        "(default): c where a C compiler and CasADi exist, else python (metrics.json 'rhs' says "
                        "which ran)")


def _add_native_option(p: argparse.ArgumentParser) -> None:
    which = p.add_mutually_exclusive_group()
    which.add_argument("--native", action="store_const", const=True, dest="native", default=None,
                       help="fly the native FMUs (C generated from the model, no Python inside; the default: "
                            "built on demand into build/fmus-native, or build/fmus3-native with --fmi 3, with "
                            "the system C compiler and CasADi); explicit, it exits 2 where they cannot be "
                            "built, where the default falls back to the pythonfmu FMUs with a note")
    which.add_argument("--pythonfmu", action="store_const", const=False, dest="native",
                       help="fly the pythonfmu FMUs (Python inside; build/fmus, or build/fmus3 with --fmi 3) "
                            "instead of the native ones: the same results, 80-95x slower")


def _add_executor_options(p: argparse.ArgumentParser) -> None:
    p = p.group("execution")
    p.add_argument("--executor", choices=("process", "dask"), default="process",
                   help="where the runs execute: worker processes of this machine (default) or a Dask cluster "
                        "(a LocalCluster of --workers processes, or the one of --scheduler; the FMUs and the "
                        "scenario are shipped to the workers, see docs/distributed.md)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="join the running dask.distributed cluster of this scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(implies --executor dask)")
    p.add_argument("--dashboard", metavar="HOST:PORT", default=None,
                   help="where the dashboard of the LocalCluster that --executor dask starts listens (default "
                        "127.0.0.1:0, this machine only, any free port; ':8787' exposes it on every interface)")


def _float_list(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got '{text}'") from None


def _add_seed_options(p: argparse.ArgumentParser, required: bool) -> None:
    p = p.group("experiment")
    p.add_argument("--seeds", type=int, metavar="N", required=required,
                   help="Monte Carlo: run every point under N noise seeds (sensor.seed) and report the mean "
                        "and spread of the metrics" if not required else "noise seeds (sensor.seed) per cell")
    p.add_argument("--seed-start", type=int, default=1, metavar="S",
                   help="first seed; the seeds are S, S+1, ..., S+N-1 (default: 1)")


def _add_global_options(p: argparse.ArgumentParser, default) -> None:
    """-v, -q and --debug: before the command (defaults) or after it (SUPPRESS: only if given).

    The -v given after the command are counted apart (``verbose_after``) and added to those
    before it by ``_Parser``: argparse would otherwise replace the count of the main parser by
    the subcommand's.
    """
    p.add_argument("-v", "--verbose", action="count", default=0 if default else argparse.SUPPRESS,
                   dest="verbose" if default else "verbose_after",
                   help="more log output (-vv: FMU debug messages)")
    p.add_argument("-q", "--quiet", action="store_true", default=False if default else argparse.SUPPRESS,
                   help="no progress bars, errors only")
    p.add_argument("--debug", action="store_true", default=False if default else argparse.SUPPRESS,
                   help="show the traceback of an unexpected error (otherwise one line)")


class _Help(argparse.HelpFormatter):
    """Help that shows every option's default (where its text does not already say it) and marks
    the required options."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.required and action.option_strings:
            text += " (required)"
        default = action.default
        shown = default not in (None, False, [], argparse.SUPPRESS) and not isinstance(default, bool)
        if shown and action.option_strings and "default" not in text:
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that adds the -v counted after the subcommand to those before it, and
    takes export-ssp's optional OUT.ssp also after options (``export-ssp SCENARIO --no-build
    OUT.ssp``), where argparse would have matched it as empty right after SCENARIO."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)
        self.groups = {}

    def group(self, title: str):
        """The argument group ``title`` (one of ``GROUPS``), created on first use.

        Parameters
        ----------
        title : str
            The group's title in ``--help``.

        Returns
        -------
        argparse._ArgumentGroup
            The group; ``add_argument`` on it adds the option to this parser.
        """
        if title not in self.groups:
            self.groups[title] = self.add_argument_group(title)
        return self.groups[title]

    def parse_known_args(self, args=None, namespace=None):
        namespace, rest = super().parse_known_args(args, namespace)
        values = vars(namespace)
        if "verbose" in values and "verbose_after" in values:
            namespace.verbose += values.pop("verbose_after")
        if values.get("out_path", False) is None and len(rest) == 1 and not rest[0].startswith("-"):
            namespace.out_path, rest = Path(rest[0]), []
        return namespace, rest


class _Subcommands(argparse._SubParsersAction):
    """Every subcommand also takes -v, -q and --debug (after the command name)."""

    def add_parser(self, name, **kwargs):
        parser = super().add_parser(name, **kwargs)
        for title in GROUPS:         # in this order in --help; an empty group is not shown
            parser.group(title)
        _add_global_options(parser.group("debugging"), default=False)
        return parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m orchestrator``, one subparser per command.

    Returns
    -------
    argparse.ArgumentParser
        The parser; ``parse_args`` gives a namespace whose ``handler`` runs the command.
    """
    parser = _Parser(
        prog="python -m orchestrator",
        description="Co-simulation of the quadrotor FMUs: run scenarios, sweep parameters, plot results.")
    _add_global_options(parser.group("debugging"), default=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, action=_Subcommands)

    p = sub.add_parser("run", help="run one scenario",
                       description="Run one scenario and write results.csv (or results.parquet, "
                                   "--results-format), metrics.json and figures/ into the output folder.")
    _add_experiment_options(p)
    pacing = p.group("pacing")
    pacing.add_argument("--realtime", action="store_true",
                   help="pace the stepping to real time (times --speed) on a monotonic clock; late steps "
                        "(overruns) are reported on screen and in metrics.json's 'realtime'")
    pacing.add_argument("--speed", type=float, metavar="X",
                   help="with --realtime or --live: X simulated seconds per wall-clock second (default: 1)")
    pacing.add_argument("--live", action="store_true",
                   help="show the flight while it runs (implies --realtime): a matplotlib window where a "
                        "display is available, else a status line in the terminal")
    p.group("debugging").add_argument("--isolate", action="store_true",
                   help="fly in a child process, so that an FMU that crashes (segfault) ends in an error "
                        "message instead of taking this process down (the results it recorded are then lost)")
    p.add_argument("--loop", choices=("auto", "kernel", "python"), default="auto",
                   help="the fixed-step loop: the compiled stepping kernel where it covers the run, else the "
                        "Python loop (auto, the default), the kernel or an error (kernel), or the Python loop "
                        "(python); metrics.json's 'loop' says which ran and why")
    p.set_defaults(handler=cmd_run)

    p = sub.add_parser("sweep", help="run a scenario over a parameter grid",
                       description="Run a scenario once per point of a parameter grid (the scenario's "
                                   "[sweep] grid and/or --grid options), in parallel worker processes "
                                   "or on a Dask cluster (--executor dask); one subfolder per point (its "
                                   "results.parquet, or results.csv with --results-format csv, and metrics.json) "
                                   "plus summary.parquet, summary.csv and summary.json.")
    _add_experiment_options(p)
    p.group("experiment").add_argument("--grid", action="append", default=[], metavar="INSTANCE.PARAM=V1,V2,...",
                   help="values of one parameter (repeatable; replaces the scenario's values for that key)")
    p.group("execution").add_argument("--workers", type=int, metavar="N",
                                      help="worker processes (default: number of CPUs)")
    p.group("experiment").add_argument("--reference", action="store_true",
                   help="run the monolithic reference (see 'reference') at each point instead of the "
                        "co-simulation; ideal scenarios only")
    _add_rhs_option(p.group("experiment"))
    _add_executor_options(p)
    p.group("execution").add_argument("--resume", action="store_true",
                   help="complete an interrupted sweep in --out: points whose folder holds a finished run "
                        "(metrics.json status completed or failed, same parameters) are not run again")
    p.group("execution").add_argument("--isolate", action="store_true",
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
                                   "folder (default: runs/<scenario>-robustness/). Each run records a few "
                                   "columns every 0.05 s unless --output-interval says otherwise.")
    _add_experiment_options(p, out_default="runs/<scenario name>-robustness/")
    p.group("experiment").add_argument("--scales", required=True, metavar="S1,S2,...", type=_float_list,
                   help="noise scales s, e.g. 0,0.01,0.03,0.1,0.3,1")
    p.group("experiment").add_argument("--eps1", metavar="E1,E2,...", type=_float_list,
                   help="values of controller.eps1 (default: the scenario's)")
    p.group("execution").add_argument("--workers", type=int, metavar="N",
                                      help="worker processes (default: number of CPUs)")
    _add_executor_options(p)
    _add_seed_options(p, required=True)
    p.set_defaults(handler=cmd_robustness)

    p = sub.add_parser("reference", help="monolithic reference of an ideal scenario (scipy solve_ivp)",
                       description="Integrate the scenario's ideal loop (Quadrotor, Controller, Trajectory) "
                                   "as ONE ODE with scipy's solve_ivp (DOP853) at tight tolerance, with the "
                                   "same mathematics as the FMUs, and write it in the run format "
                                   "(results.csv, metrics.json, figures/), so that the co-simulation error "
                                   "can be measured. Default output folder: runs/<scenario>-reference/.")
    _add_experiment_options(p, out_default="runs/<scenario name>-reference/", algorithm=False)
    p.group("algorithm").add_argument("--rtol", type=float, default=1e-10,
                                      help="relative tolerance of DOP853, at least 2.2e-14 (default: 1e-10)")
    p.group("algorithm").add_argument("--atol", type=float, default=1e-12,
                                      help="absolute tolerance of DOP853 (default: 1e-12)")
    _add_rhs_option(p.group("algorithm"))
    p.set_defaults(handler=cmd_reference)

    p = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive (.ssp)",
                       description="Write the scenario (with --set overrides and experiment options applied) "
                                   "as an SSP 1.0 archive: SystemStructure.ssd (components, connectors, "
                                   "connections, units, parameter values, default experiment) and the FMUs "
                                   "under resources/. 'run' accepts the archive (or an extracted .ssd) as "
                                   "its SCENARIO.")
    _add_system_options(p)
    p.add_argument("out_path", type=Path, metavar="OUT.ssp", nargs="?",
                   help="archive to write (default: runs/<scenario name>.ssp; the repository's .gitignore "
                        "covers runs/ and *.ssp files at its top level)")
    p.add_argument("--parameter-values", choices=("inline", "ssv"), default="inline",
                   help="parameter sets inline in the SSD (default) or as resources/<instance>.ssv files")
    p.set_defaults(handler=cmd_export_ssp)

    p = sub.add_parser("cross-check", help="run a scenario in another FMI master and compare",
                       description="Export the scenario to SSP, run it in another co-simulation master "
                                   "(libcosim, ecos, fmpy.ssp) and in this orchestrator, both Jacobi at the "
                                   "same step, and print the largest position difference; also against a "
                                   "replica of the tool's calling order (see orchestrator.studies.interop).")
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
    p.add_argument("--format", choices=FIGURE_FORMATS, default="png", help="figure format (default: png)")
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
    p.group("output").add_argument(
        "--out", type=Path, metavar="FILE",
        help="the FILE to write, not a folder (unlike the other commands' --out): flight.gif or flight.mp4, "
             "or frame.png for one still at --to (default: RUN_DIR/flight.gif of the first folder)")
    p.group("pacing").add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="simulated seconds per second of animation (default: 1)")
    p.group("pacing").add_argument("--fps", type=int, default=10, metavar="N", help="frames per second (default: 10)")
    p.group("pacing").add_argument("--from", type=float, dest="t_from", metavar="T", help="first simulated time, s (default: start)")
    p.group("pacing").add_argument("--to", type=float, dest="t_to", metavar="T", help="last simulated time, s (default: end)")
    p.group("output").add_argument("--size", default="640x480", metavar="WxH", help="frame size in pixels (default: 640x480)")
    p.set_defaults(handler=cmd_animate)

    p = sub.add_parser("compare", help="the largest difference of every variable between runs",
                       description="Compare run folders (of 'run', 'reference' or a sweep's points): for every "
                                   "variable RUN_A and RUN_B both recorded, print the largest |A - B|, the time it "
                                   "occurs and both values there; write differences.csv (and .parquet) and the "
                                   "position difference p_A - p_B over time (position_difference.png) into the "
                                   "output folder. With more folders, each is compared with RUN_A. RUN_B is "
                                   "interpolated linearly onto RUN_A's times when they recorded different times. "
                                   "A co-simulation against its 'reference' gives the co-simulation error.")
    p.add_argument("run_dirs", type=Path, nargs="+", metavar="RUN_DIR", help="RUN_A RUN_B [RUN_C ...]")
    p.group("output").add_argument("--out", type=Path, metavar="DIR",
                                   help="output folder (default: runs/compare/<A>-vs-<B>/; with three or more "
                                        "runs one <A>-vs-<X>/ subfolder per comparison)")
    p.group("output").add_argument("--format", choices=FIGURE_FORMATS, default="png",
                                   help="figure format (default: png)")
    p.set_defaults(handler=cmd_compare)

    p = sub.add_parser("paper", help="run the paper's Sections 5 and 6 and write one report",
                       description="Run Section 5 (the ideal flight paper-ideal with its monolithic reference, "
                                   "the eps grid paper-ideal-sweep through the reference and co-simulated) and "
                                   "Section 6 (practical-rf and practical-helix, the practical grid "
                                   "practical-sweep, the printed noise of paper-practical-rf/-helix over several "
                                   "seeds, a small robustness map) on the chosen executor, and write every "
                                   "figure and table and report.md (measured numbers and timings) into one "
                                   "folder (default: runs/paper/, runs/paper-quick/ with --quick).")
    p.group("experiment").add_argument("--quick", action="store_true",
                   help="the short version (seconds on the native FMUs): 2 s flights and 2 x 2 grids (checks the pipeline; not the "
                        "paper's numbers)")
    p.group("output").add_argument("--out", type=Path, metavar="DIR",
                                   help="report folder (default: runs/paper/, runs/paper-quick/ with --quick)")
    p.group("execution").add_argument("--resume", action="store_true",
                                      help="complete an interrupted paper run in --out: the sweeps keep their "
                                           "finished points (as sweep --resume); the robustness map runs again")
    p.group("execution").add_argument("--workers", type=int, metavar="N",
                                      help="worker processes (default: number of CPUs)")
    _add_executor_options(p)
    p.group("experiment").add_argument("--fmu-dir", action="append", type=Path, default=[], metavar="DIR",
                   help="also look for FMUs here (before the build folder; repeatable)")
    p.group("experiment").add_argument("--no-build", action="store_true",
                                       help="do not call build_fmus.ensure_built() first")
    _add_native_option(p.group("experiment"))
    p.group("experiment").add_argument("--grid-step", type=float, metavar="S",
                   help="master step of the co-simulated eps grid (default: 0.05 ms on the native FMUs, at which "
                        "the eps1 = 0.1 row is within 5 %% of the reference, docs/section5.md; the scenario's "
                        "0.5 ms with --pythonfmu)")
    p.group("output").add_argument("--format", choices=FIGURE_FORMATS, default="png",
                                   help="figure format (default: png)")
    p.set_defaults(handler=cmd_paper, results_format=None)

    p = sub.add_parser("list", help="list the shipped scenarios",
                       description="List the scenarios shipped with the package, with their descriptions.")
    p.set_defaults(handler=cmd_list)
    return parser


