"""One flight in a child process (``run --isolate``), so that a crash inside an FMU is an error message.

A segfault in an FMU's binary kills the process it runs in; no check can rule it out for an
FMU someone else built. ``run_in_child`` runs ``master.run`` in a child process
(``pool.run_tasks``: spawn, its own process group, signals passed on, no orphan) and gives
back what ``master.run`` would have: the Results (written into ``out_dir`` by the child), a
SimulationError with its results, or :class:`ChildDied` when the process ended without an
answer (then only the rows it had streamed to results.partial.csv are left, up to about a
second before it died).
"""
from __future__ import annotations

from pathlib import Path

from .pool import Crash, Raised, run_tasks
from ..results.recorder import Results
from ..core.status import PointStatus, RunStatus


class ChildDied(Exception):
    """The child process of an isolated flight ended without an answer (killed or crashed).

    Parameters
    ----------
    *args
        The message, as for any exception.
    """


def _flight(task: tuple) -> tuple:
    """In the child: run the flight; SimulationError is returned as its fields (it does not pickle)."""
    from ..analysis.metrics import register_domain_metrics
    from ..core import signals
    from ..master.runner import SimulationError, run

    register_domain_metrics()
    system, out_dir, loop = task
    try:
        return RunStatus.COMPLETED, run(system, out_dir=out_dir, progress=lambda t: signals.raise_pending(),
                                        loop=loop)
    except SimulationError as exc:
        return RunStatus.FAILED, (exc.instance, exc.call, exc.time, exc.status, exc.fmu_message, exc.results,
                                  str(exc), exc.condition)


def _streamed(out_dir) -> str:
    """What is left of a flight whose process died: the rows it had streamed (``results.rowstream``)."""
    from ..results.store import PARTIALS, read_results

    path = next((Path(out_dir) / name for name in PARTIALS if (Path(out_dir) / name).is_file()),
                Path(out_dir) / PARTIALS[0])
    try:
        time = read_results(path, columns=[])[0]
    except (OSError, ValueError):
        time = []
    if not len(time):
        return "nothing it had recorded reached the disk"
    return (f"the {len(time)} rows it had streamed, up to t = {time[-1]:g} s, are in {path} "
            f"(the last second of the flight is lost)")


def run_in_child(system, out_dir: str | Path, loop: str = "auto") -> Results:
    """``master.run(system, out_dir=out_dir, loop=loop)`` in a child process (see the module docstring).

    Parameters
    ----------
    system : System
        The system to fly.
    out_dir : str or pathlib.Path
        The run folder (the child writes the results there).
    loop : {"auto", "kernel", "python"}, optional
        The master's fixed-step loop (``master.run``).

    Returns
    -------
    Results
        ``metrics["status"]`` ``RunStatus.COMPLETED``, or ``RunStatus.INTERRUPTED`` if the child
        was stopped by a signal (read back from ``out_dir``).

    Raises
    ------
    SimulationError
        As ``master.run`` does (with the results written by the child).
    ChildDied
        If the child ended without an answer.
    """
    from ..master.runner import SimulationError

    answer = run_tasks(_flight, [(system, str(out_dir), loop)], workers=1, retries=0)[0]
    if isinstance(answer, Crash):
        raise ChildDied(f"{answer.description} during the flight (an FMU crashed?); {_streamed(out_dir)}")
    if isinstance(answer, Raised):
        if answer.status == PointStatus.INTERRUPTED and (Path(out_dir) / "metrics.json").is_file():
            return Results.read(out_dir)
        raise ChildDied(f"the flight raised {answer.exception or answer.status}: {answer.message}")
    status, value = answer
    if status == RunStatus.COMPLETED:
        return value
    instance, call, time, fmi_status, message, results, text, condition = value
    error = SimulationError(instance, call, time, fmi_status, message, results, condition)
    error.args = (text,)          # the child's own message (a NonFiniteOutput's names the output)
    raise error
