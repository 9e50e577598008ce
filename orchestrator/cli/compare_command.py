"""The ``compare`` command: the largest difference of every variable between runs, and the
position difference drawn; and the line ``reference`` prints about its matching run."""
from __future__ import annotations

import json
from pathlib import Path

from ..system.preflight import check_output_dir
from ..system import ConfigurationError
from .common import EXIT_OK, RUNS_DIR

__all__ = ["cmd_compare", "matching_run_line"]


def cmd_compare(args) -> int:
    """``compare RUN_A RUN_B [RUN_C ...]``: every further run against the first.

    Parameters
    ----------
    args : argparse.Namespace
        ``run_dirs`` (two or more folders), ``out`` (the figure folder), ``format``, ``quiet``.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    orchestrator.system.ConfigurationError
        Fewer than two folders, a folder without results, or runs with nothing in common.
    """
    from ..views.compare import compare_runs, format_comparison, write_comparison

    if len(args.run_dirs) < 2:
        raise ConfigurationError("compare needs at least two run folders (RUN_A RUN_B)")
    first = args.run_dirs[0]
    for other in args.run_dirs[1:]:
        try:
            comparison = compare_runs(first, other)
        except (FileNotFoundError, ValueError) as exc:
            raise ConfigurationError(f"compare: {exc}") from None
        name = f"{Path(first).resolve().name}-vs-{Path(other).resolve().name}"
        base = args.out if args.out is not None else RUNS_DIR / "compare"
        out = check_output_dir(base / name if len(args.run_dirs) > 2 or args.out is None else base)
        files = write_comparison(comparison, out, args.format)
        if not args.quiet:
            print(format_comparison(comparison))
            print(f"written: {', '.join(str(f) for f in files)}")
            print()
    return EXIT_OK


def matching_run_line(reference_dir: Path, system) -> str | None:
    """One line on the co-simulation error, when the run ``reference`` matches exists.

    The matching run is ``runs/<scenario name>/`` when its metrics.json names the same scenario,
    stop time and parameter values as ``system``.

    Parameters
    ----------
    reference_dir : pathlib.Path
        The reference's folder, just written.
    system : orchestrator.system.System
        The system the reference integrated.

    Returns
    -------
    str or None
        ``"co-simulation error against runs/<name>/: largest ||p_run - p_ref|| = ... m at t = ... s"``,
        or None when there is no matching run (or it cannot be compared).
    """
    from ..views.compare import compare_runs
    from ..results.recorder import jsonable

    run_dir = RUNS_DIR / system.name
    if run_dir.resolve() == reference_dir.resolve():
        return None
    try:
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    expected = {"scenario": system.name, "stop_time_s": system.experiment.stop_time,
                "parameters": jsonable(system.parameter_values)}
    if any(metrics.get(key) != value for key, value in expected.items()):
        return None
    try:
        largest = compare_runs(run_dir, reference_dir).largest_position_difference()
    except (FileNotFoundError, ValueError):
        return None
    if largest is None:
        return None
    return (f"co-simulation error of {run_dir}/ against this reference: largest ||p_run - p_ref|| = "
            f"{largest[0]:.4g} m at t = {largest[1]:.6g} s (python -m orchestrator compare {run_dir} "
            f"{reference_dir} for every variable)")
