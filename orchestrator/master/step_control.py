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

from .algorithms import PredictorCorrector

log = logging.getLogger(__name__)

__all__ = ["record_times", "run_adaptive", "step_size_metrics"]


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


def _events(master, times: np.ndarray) -> np.ndarray:
    """Instants every step must land on: the recording instants and each instance's own grid."""
    exp = master.experiment
    t0, t_end = exp.start_time, exp.stop_time
    events = set(times.tolist())
    for s in master.slaves.values():
        if s.multiplier != 1:
            period = s.multiplier * exp.step
            n = int(math.floor((t_end - t0) / period + 1e-9))
            events.update(t0 + j * period for j in range(n + 1))
    return np.array(sorted(events))


def run_adaptive(master, algorithm) -> None:
    """Step ``master`` from its start to its stop time under step-size control (module docstring).

    Parameters
    ----------
    master : orchestrator.master.runner.Master
        The entered master (not imported here: the master imports this module); its recorder, ``step_log``, ``rejected_steps``, ``steps_done``,
        ``simulated_time`` and ``adaptive_time`` are updated as the run goes.
    algorithm : PredictorCorrector
        The master's algorithm, with at least one corrector iteration.

    Raises
    ------
    ValueError
        If the algorithm is not the predictor-corrector, or has no corrector iteration (no
        error estimate).
    """
    exp = master.experiment
    if not isinstance(algorithm, PredictorCorrector):
        raise ValueError("step-size control (tolerance) needs the predictor-corrector algorithm")
    if not algorithm.iterations:
        raise ValueError("step-size control needs an error estimate: corrector_iterations >= 1")
    tol = exp.tolerance
    exponent = 1.0 / (algorithm.order + 1)     # the estimate is the predictor's local error, O(h^(order+1))
    h_min = exp.min_step if getattr(exp, "min_step", None) else exp.step * 1e-3
    h_max = exp.max_step if getattr(exp, "max_step", None) else (exp.output_interval or exp.step)
    t0 = exp.start_time
    times = record_times(exp)
    events = _events(master, times)
    slaves = master.slaves
    every_op = algorithm.coupling.ops(list(slaves))
    rollback = all(s.can_get_and_set_state for s in slaves.values())
    if not rollback:
        log.warning("step-size control: %s cannot get and set its FMU state (canGetAndSetFMUstate), so no "
                    "step can be rejected; the step only adapts for the next one",
                    ", ".join(n for n, s in slaves.items() if not s.can_get_and_set_state))
    record, read_recorded, propagate = master.recorder.record, master.read_recorded, master.propagate
    progress, on_step = master.progress, master.on_step
    y, y_saved = master.y_np, np.empty_like(master.y_np)
    typed_ports = [p for s in slaves.values() for p in s.typed_outputs]
    typed_saved: list = []
    t, h = t0, min(exp.step, h_max)
    master.adaptive_time = t
    finite = master.finite
    propagate()
    read_recorded()
    finite(t)
    record(t)
    if on_step is not None:
        on_step(t, master)
    next_record, next_event = 1, 1
    while next_record < len(times):
        while events[next_event] <= t + 1e-12 * max(1.0, abs(t)):
            next_event += 1
        target = events[next_event]
        remaining = target - t
        h = min(h, h_max)
        if h >= remaining * (1.0 - 1e-9):
            h_try = remaining
        elif h > 0.5 * remaining:
            h_try = 0.5 * remaining      # two even steps rather than one and a sliver
        else:
            h_try = h
        if rollback:
            y_saved[:] = y
            algorithm.save_states(every_op)
            if typed_ports:
                typed_saved = [p.snapshot() for p in typed_ports]
        algorithm.step(t, h_try, None, states_saved=rollback)
        est = algorithm.last_error
        if est > tol and h_try > h_min * (1.0 + 1e-9) and rollback:      # rejected: back to t_k
            algorithm.restore_states(every_op)
            y[:] = y_saved
            for p, saved in zip(typed_ports, typed_saved):
                p.restore(saved)
            master.rejected_steps += 1
            h = max(h_min, h_try * max(0.2, 0.9 * (tol / est) ** exponent))
            continue
        algorithm.accept()
        master.step_log.append((t, h_try, est))
        t = target if h_try == remaining else t + h_try
        master.adaptive_time = t
        master.steps_done += 1
        master.simulated_time = t - t0
        if master.schedule.propagate_each_step:
            propagate()
        recording = abs(t - times[next_record]) <= 1e-9 * max(1.0, abs(t))
        if recording:
            read_recorded()
        if not finite.ok():
            finite(t)
        if recording:
            record(times[next_record])
            next_record += 1
            if progress is not None:
                progress(t)
        if on_step is not None:
            on_step(t, master)
        factor = 2.0 if est == 0.0 else min(2.0, max(0.2, 0.9 * (tol / est) ** exponent))
        h = min(h_max, max(h_min, h_try * factor))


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
