"""Jacobi: every instance stepped with the inputs at t_k (see ``orchestrator.master.algorithms``)."""
from __future__ import annotations

from ..coupling import Coupling


class Jacobi:
    """Parallel-style stepping: every instance with the inputs at t_k (see ``orchestrator.master.algorithms``).

    Parameters
    ----------
    coupling : Coupling
        The instances to step.
    """

    name = "jacobi"
    estimates_error = False
    order = 1
    last_error = 0.0

    def __init__(self, coupling: Coupling):
        self.coupling = coupling
        sched = coupling.schedule
        step_ops = coupling.ops(sched.step_order)
        self.step_ops = step_ops
        # feedthrough instances get their inputs in the propagation
        self.set_before = [op for op in step_ops if op.unit.name not in sched.propagation_order and op.n_in]
        self.read_after = [op for op in step_ops if op.unit.name in sched.read_after_step and op.n_out]

    def step(self, t: float, h: float, k: int | None, states_saved: bool = False) -> None:
        """Advance every instance from t to t + h with the inputs at t.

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
        c = self.coupling
        y, check, check_step, t0 = c.y, c.check, c.check_step, c.t0
        take = y.take          # the method: no Python dispatch

        def due(m):
            return m == 1 or k is None or (k + 1) % m == 0

        for s, set_real, set_args, _, _, _, _, _, _, in_np, in_src, _, _, m in self.set_before:
            if due(m):
                take(in_src, out=in_np, mode="clip")
                status = set_real(*set_args)
                if status:
                    check(status, s, s.api.set_real)
        for s, _, _, _, _, do_step, comp, tail, _, _, _, _, stop, m in self.step_ops:
            if m != 1 and k is not None:
                if (k + 1) % m:
                    continue
                status = do_step(comp, t0 + (k + 1 - m) * h, m * h, *tail)
            else:
                status = do_step(comp, t, h, *tail)
            if status or stop.value:
                check_step(status, s)
        for s, _, _, get_real, get_args, _, _, _, _, _, _, _, _, m in self.read_after:
            if due(m):
                status = get_real(*get_args)
                if status:
                    check(status, s, s.api.get_real)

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
