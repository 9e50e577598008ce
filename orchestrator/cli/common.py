"""What the subcommands share: exit statuses, the FMU folders, progress bars, figures.

The helpers of the ``run``, ``sweep``, ``reference``, ... commands (modules
``orchestrator.cli.run_commands``, ``sweep_commands`` and ``file_commands``).
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from ..system import default_fmu_dirs

__all__ = ["EXIT_OK", "EXIT_FAILED", "EXIT_CONFIG", "EXIT_INTERRUPTED", "RUNS_DIR", "print_error", "fmu_folders",
           "progress_bar", "cleared", "watch_output", "finish_output", "optional_module", "plot_figures", "experiment_options",
           "sweep_experiment_options"]

EXIT_OK, EXIT_FAILED, EXIT_CONFIG, EXIT_INTERRUPTED = 0, 1, 2, 130
RUNS_DIR = Path("runs")


def print_error(message: str) -> None:
    """Print ``error: MESSAGE`` on standard error.

    Parameters
    ----------
    message : str
        What went wrong, naming the thing at fault.
    """
    print(f"error: {message}", file=sys.stderr)


def fmu_folders(args) -> list[Path]:
    """The folders to look up FMUs in, in order.

    The ``--fmu-dir`` folders, then the folder ``build_fmus.ensure_built()`` fills (unless
    ``--no-build``), then the default folders of the FMI version ``--fmi``. The native FMUs'
    folder replaces the pythonfmu ones unless ``--pythonfmu`` is given (:data:`NATIVE_DEFAULT`).
    Without a C compiler, without CasADi, or when their build fails, an explicit ``--native`` is
    an error (one line, exit 2); the default falls back to the pythonfmu FMUs and says so in one
    line.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line (``fmu_dir``, ``no_build`` and optionally ``fmi``).

    Returns
    -------
    list of pathlib.Path
        The folders, without duplicates.
    """
    fmi = getattr(args, "fmi", 2)
    dirs = list(args.fmu_dir)
    if _wants_native(args):
        from ..fmubuild import default_folder
        built = [] if args.no_build else _ensure_built(fmi, native=True if getattr(args, "native", None) else None)
        if built is not None:
            dirs += built
            folder = default_folder(fmi, native=True)
            return dirs if folder in dirs else dirs + [folder]
    if not args.no_build:
        dirs += _ensure_built(fmi)
    for d in default_fmu_dirs(fmi):
        if d not in dirs:
            dirs.append(d)
    return dirs


#: Whether the commands fly the native FMUs when neither ``--native`` nor ``--pythonfmu`` is
#: given. Chosen from measurement (docs/native.md): they give the pythonfmu FMUs' results bit
#: for bit, 80-95x faster, and load in any FMI host.
NATIVE_DEFAULT = True


def _wants_native(args) -> bool:
    """Whether to fly the native FMUs: ``--native`` / ``--pythonfmu``, else :data:`NATIVE_DEFAULT`.

    The default needs a C compiler and CasADi; without them it falls back to the pythonfmu FMUs
    with one ``note:`` line, where an explicit ``--native`` exits 2.
    """
    from ..fmubuild import NoCompilerError, find_compiler
    explicit = getattr(args, "native", None)
    if explicit is False or (explicit is None and not NATIVE_DEFAULT):
        return False
    try:
        find_compiler()
        if importlib.util.find_spec("casadi") is None:
            raise NoCompilerError("CasADi is not installed (python3 -m pip install casadi), which generates"
                                  " the native FMUs' C")
    except NoCompilerError as error:
        if explicit:
            print_error(f"--native: {error}")
            raise SystemExit(EXIT_CONFIG) from None
        print(f"note: {error}; flying the pythonfmu FMUs instead", file=sys.stderr)
        return False
    return True


def _ensure_built(fmi: int = 2, native: bool | None = False) -> list[Path]:
    """Build the FMUs if their sources changed; the folders they are in.

    Parameters
    ----------
    fmi : int, optional
        FMI version, 2 or 3.
    native : bool or None, optional
        True: the native FMUs for an explicit ``--native`` (a failed build exits 2); None: the
        native FMUs as the default (a failed build returns None, and the caller falls back);
        False: the pythonfmu FMUs (a failed build warns and uses the FMUs as found).

    Returns
    -------
    list of pathlib.Path or None
        The folders of the built FMUs; None when a default native build failed.
    """
    try:
        build_fmus = importlib.import_module("build_fmus")
    except ImportError:
        print("note: build_fmus is not importable (install the package to build the FMUs);"
              " using the FMUs as found", file=sys.stderr)
        return []
    if native is not False:
        try:
            built = build_fmus.ensure_built(fmi=fmi, native=True)
        except Exception as exc:
            if native is None:
                print(f"note: building the native FMUs failed ({exc}); flying the pythonfmu FMUs instead",
                      file=sys.stderr)
                return None
            print_error(f"--native: building the native FMUs failed: {exc}")
            raise SystemExit(EXIT_CONFIG) from None
        return sorted({Path(p).parent for p in (built or {}).values()})
    try:
        # FMI 2.0: called without the fmi argument (an ensure_built that does not take it works too)
        built = build_fmus.ensure_built(fmi=fmi) if fmi != 2 else build_fmus.ensure_built()
    except Exception as exc:
        print(f"warning: building the FMUs failed ({exc}); using the FMUs as found", file=sys.stderr)
        return []
    return sorted({Path(p).parent for p in (built or {}).values()})


def progress_bar(total: float, quiet: bool, **kwargs):
    """A tqdm progress bar, disabled by ``-q``.

    Parameters
    ----------
    total : float or None
        The bar's total (None: unknown yet, set later with ``reset``).
    quiet : bool
        Disable the bar.
    **kwargs
        Passed on to ``tqdm.tqdm``.

    Returns
    -------
    tqdm.tqdm
        The bar.
    """
    from tqdm import tqdm
    return tqdm(total=total, disable=True if quiet else None, dynamic_ncols=True, **kwargs)


def cleared(removed: list, out: Path, quiet: bool) -> None:
    """Say, in one line, that the files of an earlier run in ``out`` were removed (``outputs.clear_*``).

    Parameters
    ----------
    removed : list of pathlib.Path
        What was removed.
    out : pathlib.Path
        The output folder.
    quiet : bool
        ``-q``: say nothing.
    """
    if removed and not quiet:
        print(f"note: {out}/ held an earlier run; removed its {len(removed)} files and folders that this run did not write again",
              file=sys.stderr)


def watch_output(args, out: Path, sweep: bool = False) -> None:
    """Note what an earlier run wrote into ``out``; ``finish_output`` removes what the command did
    not write again (``orchestrator.results.outputs``), after the command's handler returned.

    Parameters
    ----------
    args : argparse.Namespace
        The command line (the snapshot is kept on it as ``output_snapshot``).
    out : pathlib.Path
        The output folder.
    sweep : bool, optional
        The command writes a sweep folder (point folders, summary).
    """
    from ..results.outputs import snapshot

    args.output_snapshot = snapshot(out, sweep=sweep)


def finish_output(args) -> None:
    """Remove the earlier run's files the command did not write again (see ``watch_output``).

    Parameters
    ----------
    args : argparse.Namespace
        The command line; nothing happens without an ``output_snapshot``.
    """
    from ..results.outputs import remove_stale

    shot = getattr(args, "output_snapshot", None)
    if shot is not None:
        cleared(remove_stale(shot), shot.folder, args.quiet)


def optional_module(name: str):
    """Import a module that may be missing.

    Parameters
    ----------
    name : str
        The module's full name.

    Returns
    -------
    module or None
        The module, or None if it does not exist (an import error inside it propagates).
    """
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def plot_figures(out: Path, fmt: str, sweep: bool = False) -> None:
    """Draw the figures of a run or sweep folder with ``orchestrator.views.plots``, if it exists.

    Parameters
    ----------
    out : pathlib.Path
        The run or sweep folder.
    fmt : str
        Figure format (``png``, ``svg`` or ``pdf``).
    sweep : bool, optional
        ``out`` is a sweep folder (``plot_sweep``) rather than a run folder (``plot_run``).

    Returns
    -------
    list of pathlib.Path or None
        The files written, or None when plotting is unavailable or failed (a failure is printed
        as a warning, never raised).
    """
    name = "plot_sweep" if sweep else "plot_run"
    try:
        plots = optional_module("orchestrator.views.plots")
        function = getattr(plots, name, None) if plots is not None else None
        if function is not None:
            return function(out, fmt)
    except Exception as exc:
        print(f"warning: drawing the figures failed ({name}: {exc})", file=sys.stderr)
    return None


def experiment_options(args) -> dict:
    """The experiment settings the command line overrides, as ``load_system`` keywords.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    dict
        ``stop_time``, ``step``, ``algorithm``, ``output_interval`` (None: the scenario's), and the
        step-size control options that were given.
    """
    values = dict(stop_time=args.stop_time, step=args.step, algorithm=getattr(args, "algorithm", None),
                  output_interval=args.output_interval)
    for key in ("tolerance", "min_step", "max_step", "corrector_iterations", "predictor"):
        if getattr(args, key, None) is not None:
            values[key] = getattr(args, key)
    return values


def sweep_experiment_options(args) -> dict:
    """``experiment_options`` as ``sweep.run_sweep`` takes them: the step-size control under ``control``.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed command line.

    Returns
    -------
    dict
        The experiment settings, with the step-size control options in ``control``.
    """
    values = experiment_options(args)
    control = {key: values.pop(key) for key in ("tolerance", "min_step", "max_step", "corrector_iterations",
                                                 "predictor") if key in values}
    return dict(values, control=control)


