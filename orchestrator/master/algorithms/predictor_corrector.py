"""The predictor-corrector master algorithm and its error estimate (see ``orchestrator.master.algorithms``)."""
from __future__ import annotations

import logging

import numpy as np

from .gauss_seidel import GaussSeidel
from ..coupling import Coupling

log = logging.getLogger(__name__)


def error_norm(corrected: np.ndarray, predicted: np.ndarray) -> float:
    """The error measure of one step: max_j |y^c_j - y^p_j| / (1 + |y^c_j|).

    Over the outputs j compared (the connected outputs of an instance, or of all): an absolute
    error where |y| < 1 and a relative one above, so that one tolerance serves outputs in m, rad
    and N alike (the ``atol = rtol = TOL`` convention of ODE solvers, with max instead of RMS).

    Parameters
    ----------
    corrected : numpy.ndarray
        The corrected outputs y^c.
    predicted : numpy.ndarray
        The predicted outputs y^p, same shape.

    Returns
    -------
    float
        The measure (0 for no outputs).
    """
    if not len(corrected):
        return 0.0
    return float(np.max(np.abs(corrected - predicted) / (1.0 + np.abs(corrected))))


class PredictorCorrector(GaussSeidel):
    """A second-order predictor, then corrector sweeps from the saved FMU states.

    Parameters
    ----------
    coupling : Coupling
        The instances to step.
    iterations : int, default 1
        Corrector sweeps per step (0: the predictor alone, no error estimate; 1 gives the
        estimate; more iterate the implicit trapezoidal coupling).
    predictor : {"extrapolated", "gauss-seidel"}
        ``"extrapolated"`` (default): one sweep in Gauss-Seidel order in which every instance
        with inputs steps with each input held at its mean over the step, from the end value
        where the sweep already has it and from the linear extrapolation through t_k-1 and t_k
        elsewhere (the inputs that cut a loop); second order alone, no FMU state needed.
        ``"gauss-seidel"``: a plain Gauss-Seidel sweep (first order).

    Raises
    ------
    ValueError
        For a negative ``iterations`` or an unknown ``predictor``.
    """

    name = "predictor-corrector"
    PREDICTORS = ("extrapolated", "gauss-seidel")

    def __init__(self, coupling: Coupling, iterations: int = 1, predictor: str = "extrapolated"):
        super().__init__(coupling)
        if iterations < 0:
            raise ValueError(f"predictor-corrector: iterations must be >= 0, got {iterations}")
        if predictor not in self.PREDICTORS:
            raise ValueError(f"predictor-corrector: predictor must be one of {self.PREDICTORS}, got {predictor!r}")
        self.iterations = iterations
        self.predictor = predictor
        #: local error order of the predictor, O(h^(order+1)): the step-size control's exponent
        self.order = 2 if predictor == "extrapolated" else 1
        units = coupling.units
        held = [op for op in self.step_ops if op.n_in and op.multiplier == 1]
        self.corrected = [op for op in held if op.unit.can_get_and_set_state] if iterations else []
        corrected = {op.unit.name for op in self.corrected}
        self.uncorrected = [op.unit.name for op in self.step_ops if op.n_in and op.unit.name not in corrected]
        for name in self.uncorrected if iterations else ():
            s = units[name]
            why = ("its FMU cannot get and set its state (canGetAndSetFMUstate is not true)"
                   if not s.can_get_and_set_state else f"it has a step multiplier of {s.multiplier}")
            log.warning("predictor-corrector: %s is stepped once, not corrected, because %s", name, why)
        self.state_calls = {op.unit.name: op.unit.state_functions() for op in self.corrected}

        def entry(op, role):
            s = op.unit
            return op, role, s.instance.feedthrough, slice(s.offset, s.offset + s.n_connected)

        # the sweeps, resolved once: (op, role, feedthrough, slice of its connected outputs in y), role
        # "held" (step with held means), "restored" (set the saved state, then as "held"), "plain"
        # (Gauss-Seidel: end values), "refresh" (no step: end values in, outputs out)
        held_ids = {id(op) for op in held}
        self.predictor_plan = [entry(op, "held" if id(op) in held_ids else "plain") for op in self.step_ops]
        self.corrector_plan = [entry(op, "restored" if op.unit.name in corrected else "refresh")
                               for op in self.step_ops
                               if op.unit.name in corrected or (op.n_in and op.unit.instance.feedthrough)]
        self.predictor_plan = _without_unread_means(self.predictor_plan)
        self.corrector_plan = _without_unread_means(self.corrector_plan)
        y = coupling.y
        self.y0, self.yp, self.mean = np.empty_like(y), np.empty_like(y), np.empty_like(y)
        self.y_previous = np.empty_like(y)       # outputs at t_k-1 (extrapolation)
        self.h_previous: float | None = None     # t_k - t_k-1; None before the first accepted step
        self._h_pending = None
        # the error estimate: |y^c - y^p| / (1 + |y^c|) at every connected output, max per instance
        self.names = [n for n, s in units.items() if s.n_connected]
        positions = [np.arange(s.offset, s.offset + s.n_connected) for s in units.values() if s.n_connected]
        self.connected = np.concatenate(positions) if positions else np.zeros(0, dtype=np.intp)
        self.starts = np.cumsum([0] + [len(q) for q in positions[:-1]]).astype(np.intp)
        self._yc = np.empty(len(self.connected))
        self._yq = np.empty(len(self.connected))
        self.error_max = np.zeros(len(self.names))
        self.error_sq = np.zeros(len(self.names))
        self.error_steps = 0
        self.last_error = 0.0
        self.last_errors = np.zeros(len(self.names))

    # ------------------------------------------------------------------ stepping
    def step(self, t: float, h: float, k: int | None, states_saved: bool = False) -> None:
        """One step: predictor, then the corrector sweeps and the error estimate (``last_error``).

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
            The caller has just saved every instance's FMU state at t (step-size control does,
            for rejection), so the corrector's saves would be the same.
        """
        y, y0, mean = self.coupling.y, self.y0, self.mean
        y0[:] = y
        if self.corrected and not states_saved:
            self.coupling.save_states(self.corrected)
        if self.predictor == "extrapolated":
            if self.h_previous:
                # mean over [t_k, t_k + h] of the line through (t_k-1, y_k-1) and (t_k, y_k)
                np.subtract(y0, self.y_previous, out=mean)
                mean *= 0.5 * h / self.h_previous
                mean += y0
            else:
                mean[:] = y0
            self._sweep(t, h, k, self.predictor_plan)
        else:
            self.sweep(t, h, k)
        self._h_pending = h
        if not self.iterations:
            self.last_error = 0.0
            return
        self.yp[:] = y
        for _ in range(self.iterations):
            np.add(y0, y, out=mean)
            mean *= 0.5
            self._sweep(t, h, k, self.corrector_plan)
        self._estimate()

    @property
    def estimates_error(self) -> bool:
        """Whether ``last_error`` estimates the step's error (at least one corrector sweep)."""
        return self.iterations >= 1

    def accept(self) -> None:
        """The step just taken is kept: its start values become the extrapolation's previous point."""
        self.y_previous[:] = self.y0
        self.h_previous = self._h_pending

    def reject(self) -> None:
        """The step just taken is dropped: the extrapolation keeps its previous point."""
        self._h_pending = None

    def metrics(self) -> dict:
        """``metrics["predictor_corrector"]``: the corrector sweeps, the instances corrected or not, the
        error estimate over the run.

        Returns
        -------
        dict
        """
        return {"predictor_corrector": {
            "corrector_iterations": self.iterations,
            "corrected": [op.unit.name for op in self.corrected],
            "not_corrected": self.uncorrected,
            "error_estimate": self.error_metrics(),
            "error_norm": "max over connected outputs of |y_corrected - y_predicted| / (1 + |y_corrected|)",
        }}

    def _sweep(self, t: float, h: float, k: int | None, plan) -> None:
        """One sweep of ``plan`` (see ``__init__``); ``mean`` holds the inputs of "held" and "restored"
        instances and takes each instance's new end values as they come."""
        c = self.coupling
        y, y0, mean, t0, advance, refresh, check = c.y, self.y0, self.mean, c.t0, c.advance, c.refresh, c.check
        for op, role, feedthrough, segment in plan:
            m = op.multiplier
            if m != 1 and k is not None:
                if (k + 1) % m:
                    continue
                ts, hs = t0 + (k + 1 - m) * h, m * h
            else:
                ts, hs = t, h
            if role == "plain":
                advance(op, ts, hs, y)
            elif role == "refresh":
                refresh(op, y)
            else:
                if role == "restored":
                    s = op.unit
                    status = self.state_calls[s.name].set(op.component, s.fmu_state)
                    if status:
                        check(status, s, s.api.state_names.set)
                if feedthrough:
                    # a feedthrough instance's outputs at t_k+1 follow its inputs at t_k+1
                    advance(op, ts, hs, mean, read=False)
                    refresh(op, y)
                else:
                    advance(op, ts, hs, mean)
            if segment is not None and op.n_out:
                part = mean[segment]      # later instances hold the mean with these end values
                np.add(y0[segment], y[segment], out=part)
                part *= 0.5

    def _estimate(self) -> None:
        """The error estimate of the step just taken, per instance (``last_errors``) and overall."""
        if not len(self.connected):
            self.last_error = 0.0
            return
        yc, yq = self._yc, self._yq
        self.coupling.y.take(self.connected, out=yc)
        self.yp.take(self.connected, out=yq)
        np.subtract(yc, yq, out=yq)
        np.abs(yq, out=yq)
        np.abs(yc, out=yc)
        yc += 1.0
        yq /= yc
        errors = np.maximum.reduceat(yq, self.starts)
        self.last_errors = errors
        self.last_error = float(errors.max())
        np.maximum(self.error_max, errors, out=self.error_max)
        self.error_sq += errors * errors
        self.error_steps += 1

    def error_metrics(self) -> dict:
        """Per instance with connected outputs: max and RMS over the run of the step's error estimate
        (``error_norm``)."""
        n = max(1, self.error_steps)
        return {name: {"max": float(self.error_max[j]), "rms": float((self.error_sq[j] / n) ** 0.5)}
                for j, name in enumerate(self.names)}


def _without_unread_means(plan: list) -> list:
    """``plan`` with the output slice set to None where no later entry holds a mean of those outputs
    (the mean of an instance's end values is only needed by instances after it in the sweep)."""
    out = []
    for i, (op, role, feedthrough, segment) in enumerate(plan):
        positions = set(range(segment.start, segment.stop))
        later = any(r in ("held", "restored") and positions.intersection(o.in_src.tolist())
                    for o, r, _, _ in plan[i + 1:])
        out.append((op, role, feedthrough, segment if later else None))
    return out
