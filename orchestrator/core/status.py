"""How a run ended: ``RunStatus``, the value of ``metrics["status"]`` in metrics.json."""
from __future__ import annotations

import enum

__all__ = ["PointStatus", "RunStatus"]


class RunStatus(enum.StrEnum):
    """How a run (a flight, a sweep point, a reference integration) ended.

    A ``str`` enum: members compare equal to, and serialise to JSON as, their values, so
    metrics.json holds the plain strings and reads back as them.

    Attributes
    ----------
    COMPLETED : str
        ``"completed"``: the run reached its stop time.
    FAILED : str
        ``"failed"``: an FMU or the integrator stopped it (``metrics["error"]`` says why).
    INTERRUPTED : str
        ``"interrupted"``: Ctrl-C or SIGTERM; everything up to that instant is kept.
    TERMINATED : str
        ``"terminated"``: an FMU asked to end the simulation before the stop time (FMI 2.0
        fmi2Discard with fmi2Terminated, FMI 3.0 terminateSimulation); not a failure
        (``metrics["termination"]`` says which instance and when).
    """

    COMPLETED = "completed"
    FAILED = "failed"
    INTERRUPTED = "interrupted"
    TERMINATED = "terminated"


class PointStatus(enum.StrEnum):
    """How a sweep point ended: the ``status`` of its row (summary.json, summary.csv).

    A point whose run returned has its run's ``RunStatus`` (the same four values); the sweep adds
    three of its own for a point whose run did not return. A ``str`` enum, as ``RunStatus``: a
    member equals its value, and ``PointStatus.COMPLETED == RunStatus.COMPLETED``.

    Attributes
    ----------
    COMPLETED, FAILED, INTERRUPTED, TERMINATED : str
        The run's ``RunStatus``.
    ERROR : str
        ``"error"``: the run raised instead of returning (a bug or a broken file); the row's
        ``error`` names the exception.
    CRASHED : str
        ``"crashed"``: the worker process died (killed, a crash in an FMU), the second attempt too.
    NOT_RUN : str
        ``"not run"``: the sweep was interrupted before the point started.
    """

    COMPLETED = RunStatus.COMPLETED.value
    FAILED = RunStatus.FAILED.value
    INTERRUPTED = RunStatus.INTERRUPTED.value
    TERMINATED = RunStatus.TERMINATED.value
    ERROR = "error"
    CRASHED = "crashed"
    NOT_RUN = "not run"
