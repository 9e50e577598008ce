"""How a run ended: ``RunStatus``, the value of ``metrics["status"]`` in metrics.json."""
from __future__ import annotations

import enum

__all__ = ["RunStatus"]


class RunStatus(enum.StrEnum):
    """How a run (a flight, a sweep point, a reference integration) ended.

    A ``str`` enum: members compare equal to, and serialise to JSON as, their values, so
    metrics.json files written before this type existed read the same.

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
