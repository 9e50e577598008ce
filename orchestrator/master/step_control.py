"""Step-size control: the loop of a run with ``experiment.tolerance`` (predictor-corrector only).

The step adapts within [min_step, max_step] so that the error estimate of each step
(``algorithms.error_norm``: max over every connected output of |y^c - y^p| / (1 + |y^c|))
stays under the tolerance::

    h_new = h * min(2, max(0.2, 0.9 * (tol / est)^(1/(p+1))))

where the estimate is the predictor's local error, O(h^(p+1)), p = 2 for the extrapolated
predictor and 1 for the Gauss-Seidel one. A step whose estimate exceeds the tolerance is
rejected: every instance is set back to its FMU state at t_k (and the output buffer and the
non-Real values to theirs) and the step is repeated with the smaller h; that needs every
instance to get and set its FMU state (canGetAndSetFMUstate), otherwise no step is rejected
and h only adapts for the next one. Steps end exactly on the recording instants
(start_time + j * output_interval, and the stop time) and on the grid of every instance with
its own communication step (the sample instants of a sampling block). The accepted steps are
kept (``Master.step_log``, written as steps.csv) with their estimates; ``step_size_metrics``
sums them up for metrics.json.
"""
from __future__ import annotations

import logging
import math

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["record_times", "FixedStep", "AdaptiveStep", "step_size_metrics"]


def record_times(experiment) -> np.ndarray:
    """The recording instants under step-size control.

    Parameters
    ----------
    experiment : Experiment
        The system's experiment (``start_time``, ``stop_time``, ``step``, ``output_interval``).

    Returns
    -------
    numpy.ndarray
        start_time + j * output_interval (the step if there is no output interval) up to the
        stop time, and the stop time itself if it is not on that grid, s.
    """
    exp = experiment
    interval = exp.output_interval or exp.step
    n = int(math.floor((exp.stop_time - exp.start_time) / interval + 1e-9))
    times = [exp.start_time + j * interval for j in range(n + 1)]
    if exp.stop_time - times[-1] > 1e-9 * interval:
        times.append(exp.stop_time)
    return np.array(times)


def _events(experiment, units: dict, times: np.ndarray) -> np.ndarray:
    """Instants every step must land on: the recording instants and each instance's own grid."""
    exp = experiment
    t0, t_end = exp.start_time, exp.stop_time
    events = set(times.tolist())
    for s in units.values():
        if s.multiplier != 1:
            period = s.multiplier * exp.step
            n = int(math.floor((t_end - t0) / period + 1e-9))
            events.update(t0 + j * period for j in range(n + 1))
    return np.array(sorted(events))


class FixedStep:
    """The trivial step controller: t_k = start_time + k * step, counted in whole steps, never accumulated.

    The master's loop (``orchestrator.master.runner.Master``) asks a step controller, at every
    communication point, for ``time``, ``index`` (the master step k, or None), ``record_time()``,
    ``progress_due()`` and ``done()``, and calls ``step(algorithm)``, which advances the run by one
    communication step, calls the algorithm's ``accept`` (or ``reject`` and steps again), and
    returns the step actually taken.

    Parameters
    ----------
    experiment : Experiment
        ``start_time``, ``step``, ``n_steps``, ``steps_per_output``.

    Attributes
    ----------
    k : int
        The current master step.
    step_log : list
        Empty (it logs no steps).
    rejected_steps : int
        0.
    """

    def __init__(self, experiment):
        self.t0, self.h = experiment.start_time, experiment.step
        self.n_steps, self.record_every = experiment.n_steps, experiment.steps_per_output
        self.progress_every = max(1, self.n_steps // 500)
        self.k = 0
        self.step_log: list = []
        self.rejected_steps = 0

    @property
    def time(self) -> float:
        """The communication point t_k, s."""
        return self.t0 + self.k * self.h

    @property
    def index(self) -> int:
        """The master step k (instances with a step multiplier step on their own grid)."""
        return self.k

    @property
    def steps_done(self) -> int:
        """Accepted steps so far."""
        return self.k

    @property
    def simulated_time(self) -> float:
        """Seconds simulated so far (k * step)."""
        return self.k * self.h

    def record_time(self) -> float | None:
        """The time to record now (every ``steps_per_output`` steps and at the stop time), else None.

        Returns
        -------
        float or None
            t_k, or None.
        """
        k = self.k
        return self.t0 + k * self.h if k % self.record_every == 0 or k == self.n_steps else None

    def progress_due(self) -> bool:
        """Whether the progress callback is due now (about 500 times per run).

        Returns
        -------
        bool
        """
        return self.k % self.progress_every == 0

    def done(self) -> bool:
        """Whether the stop time is reached.

        Returns
        -------
        bool
        """
        return self.k == self.n_steps

    def step(self, algorithm) -> float:
        """Advance by one master step: ``algorithm.step(t_k, h, k)``, then ``accept``.

        Parameters
        ----------
        algorithm : MasterAlgorithm
            The run's algorithm.

        Returns
        -------
        float
            The step taken, s.
        """
        algorithm.step(self.t0 + self.k * self.h, self.h, self.k)
        algorithm.accept()
        self.k += 1
        return self.h


class AdaptiveStep:
    """Step-size control (see the module docstring) as a step controller (``FixedStep`` says the protocol).

    Parameters
    ----------
    experiment : Experiment
        With ``tolerance`` (and optionally ``min_step``, ``max_step``).
    units : dict of str to Slave
        The instances (their step multipliers and FMU-state capability).
    y : numpy.ndarray
        The output buffer (saved and restored on a rejection).
    algorithm : MasterAlgorithm
        The run's algorithm; it must estimate its error (``estimates_error``).

    Raises
    ------
    ValueError
        If the algorithm gives no error estimate.

    Attributes
    ----------
    step_log : list of tuple
        (t_start, h, error estimate) of the accepted steps.
    rejected_steps : int
        Steps rejected so far.
    """

    index = None       # every instance steps every step

    def __init__(self, experiment, units: dict, y: np.ndarray, algorithm):
        exp = experiment
        if not getattr(algorithm, "estimates_error", False):
            raise ValueError("step-size control needs an error estimate: the predictor-corrector with "
                             "corrector_iterations >= 1")
        self.tol = exp.tolerance
        self.exponent = 1.0 / (algorithm.order + 1)    # the estimate is the predictor's local error, O(h^(order+1))
        self.h_min = exp.min_step if getattr(exp, "min_step", None) else exp.step * 1e-3
        self.h_max = exp.max_step if getattr(exp, "max_step", None) else (exp.output_interval or exp.step)
        self.t0 = exp.start_time
        self.times = record_times(exp)
        self.events = _events(exp, units, self.times)
        self.coupling = algorithm.coupling
        self.all_ops = self.coupling.ops(list(units))
        self.rollback = all(s.can_get_and_set_state for s in units.values())
        if not self.rollback:
            log.warning("step-size control: %s cannot get and set its FMU state (canGetAndSetFMUstate), so no "
                        "step can be rejected; the step only adapts for the next one",
                        ", ".join(n for n, s in units.items() if not s.can_get_and_set_state))
        self.y, self.y_saved = y, np.empty_like(y)
        self.typed_ports = [p for s in units.values() for p in s.typed_outputs]
        self.time = self.t0
        self.h = min(exp.step, self.h_max)
        self.next_record, self.next_event = 0, 1
        self.steps_done = 0
        self.step_log: list[tuple[float, float, float]] = []
        self.rejected_steps = 0
        self._recorded = False

    @property
    def simulated_time(self) -> float:
        """Seconds simulated so far."""
        return self.time - self.t0

    def record_time(self) -> float | None:
        """The recording instant reached now (exactly, from the grid), else None.

        Returns
        -------
        float or None
        """
        t, times = self.time, self.times
        self._recorded = False
        if self.next_record < len(times) and abs(t - times[self.next_record]) <= 1e-9 * max(1.0, abs(t)):
            self.next_record += 1
            self._recorded = True
            return float(times[self.next_record - 1])
        return None

    def progress_due(self) -> bool:
        """Whether the progress callback is due: at the recording instants after the start.

        Returns
        -------
        bool
        """
        return self._recorded and self.steps_done > 0

    def done(self) -> bool:
        """Whether every recording instant is reached.

        Returns
        -------
        bool
        """
        return self.next_record >= len(self.times)

    def step(self, algorithm) -> float:
        """One accepted step from ``time``: tried, rejected and retried smaller until the error
        estimate is within the tolerance (or the step is the smallest, or no state can be restored).

        Parameters
        ----------
        algorithm : MasterAlgorithm
            The run's algorithm.

        Returns
        -------
        float
            The step taken, s.
        """
        t, tol, events, coupling = self.time, self.tol, self.events, self.coupling
        while events[self.next_event] <= t + 1e-12 * max(1.0, abs(t)):
            self.next_event += 1
        target = events[self.next_event]
        remaining = target - t
        h = self.h
        while True:
            h = min(h, self.h_max)
            if h >= remaining * (1.0 - 1e-9):
                h_try = remaining
            elif h > 0.5 * remaining:
                h_try = 0.5 * remaining      # two even steps rather than one and a sliver
            else:
                h_try = h
            if self.rollback:
                self.y_saved[:] = self.y
                coupling.save_states(self.all_ops)
                typed_saved = [p.snapshot() for p in self.typed_ports]
            algorithm.step(t, h_try, None, states_saved=self.rollback)
            est = algorithm.last_error
            if est > tol and h_try > self.h_min * (1.0 + 1e-9) and self.rollback:      # rejected: back to t_k
                algorithm.reject()
                coupling.restore_states(self.all_ops)
                self.y[:] = self.y_saved
                for p, saved in zip(self.typed_ports, typed_saved):
                    p.restore(saved)
                self.rejected_steps += 1
                h = max(self.h_min, h_try * max(0.2, 0.9 * (tol / est) ** self.exponent))
                continue
            break
        algorithm.accept()
        self.step_log.append((t, h_try, est))
        self.time = target if h_try == remaining else t + h_try
        self.steps_done += 1
        factor = 2.0 if est == 0.0 else min(2.0, max(0.2, 0.9 * (tol / est) ** self.exponent))
        self.h = min(self.h_max, max(self.h_min, h_try * factor))
        return h_try


def step_size_metrics(tolerance: float, step_log: list, rejected_steps: int) -> dict:
    """``metrics["step_size_control"]`` of a run under step-size control.

    Parameters
    ----------
    tolerance : float
        The experiment's tolerance.
    step_log : list of tuple
        The accepted steps, (t_start, h, error estimate) each.
    rejected_steps : int
        How many steps were rejected.

    Returns
    -------
    dict
        ``tolerance``, ``accepted_steps``, ``rejected_steps`` and the ``min_step_s``,
        ``max_step_s`` and ``mean_step_s`` of the accepted steps (None if there are none).
    """
    sizes = np.array([h for _, h, _ in step_log]) if step_log else np.zeros(0)
    return {
        "tolerance": tolerance,
        "accepted_steps": len(step_log),
        "rejected_steps": rejected_steps,
        "min_step_s": float(sizes.min()) if len(sizes) else None,
        "max_step_s": float(sizes.max()) if len(sizes) else None,
        "mean_step_s": float(sizes.mean()) if len(sizes) else None,
    }
