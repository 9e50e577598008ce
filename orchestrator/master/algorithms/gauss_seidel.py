"""Gauss-Seidel, the default master algorithm (see ``orchestrator.master.algorithms``)."""
from __future__ import annotations

from ..coupling import Coupling


class GaussSeidel:
    """Sequential stepping in the schedule's order (see ``orchestrator.master.algorithms``).

    Parameters
    ----------
    coupling : Coupling
        The instances to step.
    """

    name = "gauss-seidel"
    estimates_error = False
    order = 1
    last_error = 0.0

    def __init__(self, coupling: Coupling):
        self.coupling = coupling
        self.step_ops = coupling.ops(coupling.schedule.step_order)

    def step(self, t: float, h: float, k: int | None, states_saved: bool = False) -> None:
        """Advance every instance from t to t + h.

        Parameters
        ----------
        t : float
            The communication point t_k, s.
        h : float
            The master step, s.
        k : int or None
            The master step index (instances with a step multiplier step on their own grid);
            None under step-size control (every instance steps every step).
        states_saved : bool, default False
            The caller saved every instance's FMU state at t (not needed here).
        """
        self.sweep(t, h, k)

    def accept(self) -> None:
        """The step just taken is kept (nothing to remember here)."""

    def reject(self) -> None:
        """The step just taken is dropped (nothing to forget here)."""

    def metrics(self) -> dict:
        """What this algorithm adds to metrics.json (nothing).

        Returns
        -------
        dict
        """
        return {}

    def sweep(self, t: float, h: float, k: int | None) -> None:
        """One Gauss-Seidel sweep: each instance in turn sets its inputs, steps, reads its outputs.

        Parameters
        ----------
        t : float
            The communication point t_k, s.
        h : float
            The master step, s.
        k : int or None
            The master step index (instances with a step multiplier step on their own grid);
            None under step-size control (every instance steps every step).
        """
        c = self.coupling
        y, advance, t0 = c.y, c.advance, c.t0
        for op in self.step_ops:
            m = op.multiplier
            if m != 1 and k is not None:
                if (k + 1) % m:
                    continue
                advance(op, t0 + (k + 1 - m) * h, m * h, y)
            else:
                advance(op, t, h, y)
