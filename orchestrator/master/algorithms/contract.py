"""The contract between the stepping loop and a master algorithm: ``MasterAlgorithm``."""
from __future__ import annotations

from typing import Protocol

from ..coupling import Coupling

__all__ = ["MasterAlgorithm"]


class MasterAlgorithm(Protocol):
    """The contract of a master algorithm: how the stepping loop drives it (the model: scipy's ``OdeSolver``).

    Construction: ``Algorithm(coupling, **options)``, once per run, after the instances are
    initialized. Then, per communication step from t (``orchestrator.master.step_control``'s
    step controllers make the calls)::

        step(t, h, k, states_saved)    advance every instance from t to t + h
        accept()  or  reject()         exactly one of them, after every step

    ``accept`` keeps the step: only now may the algorithm make what the step computed its past
    (the predictor-corrector's extrapolation point y(t_k-1) and t_k - t_k-1). ``reject`` drops it:
    the caller has set every instance, the output buffer and the typed values back to their state
    at t and will call ``step`` again from t with a smaller h; the algorithm forgets what ``step``
    computed. A fixed step always accepts. What an algorithm may keep between steps: its own
    buffers and what ``accept`` made the past; never the instances' state (the caller owns the FMU
    states of a rollback, ``Coupling.save_states``).

    ``step`` raises ``SimulationError`` (an FMU failed) or ``Termination`` (an FMU asked to end)
    from the status checks; the loop then stops. ``k`` is the master step index (instances with a
    step multiplier step on their own grid), None under step-size control. ``states_saved``: the
    caller has just saved every instance's FMU state at t (step-size control does, for a
    rollback), so the algorithm need not save its own.

    Attributes
    ----------
    name : str
        Its scenario name (``[experiment] algorithm``).
    coupling : Coupling
        The instances it steps.
    step_ops : list of tuple
        Its ops in stepping order.
    estimates_error : bool
        Whether ``last_error`` estimates each step's local error (step-size control needs it).
    order : int
        The local error order p of that estimate, O(h^(p+1)).
    last_error : float
        The error estimate of the step just taken (0 without an estimate).
    """

    name: str
    coupling: Coupling
    step_ops: list
    estimates_error: bool
    order: int
    last_error: float

    def step(self, t: float, h: float, k: int | None, states_saved: bool = False) -> None:
        """Advance every instance from t to t + h (see the class docstring).

        Parameters
        ----------
        t : float
            The communication point, s.
        h : float
            The step, s.
        k : int or None
            The master step index; None under step-size control.
        states_saved : bool, default False
            The caller has just saved every instance's FMU state at t.
        """

    def accept(self) -> None:
        """Keep the step just taken."""

    def reject(self) -> None:
        """Drop the step just taken (the caller has restored the instances)."""

    def metrics(self) -> dict:
        """What the algorithm adds to metrics.json (``{}`` for none)."""
