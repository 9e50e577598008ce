"""Command line: ``python -m orchestrator {run,sweep,robustness,reference,paper,plot,animate,list,...} ...``
(``--help`` on each).

A thin shell over the library: ``system.load_system``, ``master.run``, ``sweep.run_sweep``,
``plots.plot_run``, ``animate.animate`` and ``realtime.Pacer`` / ``live.open_live_view``.
User mistakes (a bad scenario, a bad ``--set``, an FMU failing mid-run) print one clear
message and exit non-zero, without a traceback; the results recorded up to a failure are
still written.

Exit status: 0 done (also when an FMU ended the simulation itself), 1 the simulation failed
(or nothing to plot), 2 bad configuration or usage (an unusable output folder included),
128 + the signal number when stopped by a signal: 130 SIGINT (Ctrl-C), 143 SIGTERM, 129 SIGHUP,
131 SIGQUIT
(see docs/reliability.md). ``--debug`` shows the traceback of an unexpected error, which is
otherwise one line.

Modules: ``parser`` (the options of every command), ``common`` (what the commands share),
``run_commands`` (run, reference), ``sweep_commands`` (sweep, robustness, paper) and
``file_commands`` (plot, animate, list, export-ssp, cross-check).
"""
from __future__ import annotations

import logging
import os
import sys

from ..analysis.metrics import register_domain_metrics
from ..core import outlock, signals
from ..system.preflight import OutputError, discard_created_folders, forget_created_folders
from ..system import ConfigurationError
from .common import EXIT_CONFIG, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, finish_output, print_error
from .parser import build_parser

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_FAILED", "EXIT_CONFIG", "EXIT_INTERRUPTED"]


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit raises no second BrokenPipeError."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 done, 1 the simulation failed, 2 bad configuration or usage,
        128 + the signal number when stopped by a signal (see the module docstring).
    """
    args = build_parser().parse_args(argv)
    level = logging.ERROR if args.quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s")
    forget_created_folders()
    register_domain_metrics()               # the quadrotor's metrics in every run's metrics.json
    with signals.handled():
        try:
            try:
                return args.handler(args)
            finally:
                finish_output(args)
        except (ConfigurationError, OutputError) as exc:
            outlock.release()                # first: its .lock file would keep the folder
            discard_created_folders()        # no empty runs/<name>/ left by a refused command
            print_error(str(exc))
            return EXIT_CONFIG
        except BrokenPipeError:               # the reader closed early (``list | head -1``): no failure
            _quiet_stdout()
            return EXIT_OK
        except KeyboardInterrupt as exc:     # SIGINT, SIGTERM, SIGHUP (signals.Interrupted)
            print_error(f"interrupted by {signals.signal_name(exc)}")
            return signals.exit_code(exc)
        except Exception as exc:
            if args.debug:
                raise
            print_error(f"{args.command} failed: {type(exc).__name__}: {exc} (--debug shows the traceback)")
            return EXIT_FAILED
        finally:
            outlock.release()          # the output folders this command locked
