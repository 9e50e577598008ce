"""Master algorithms: how one communication step t_k -> t_k+1 advances the instances.

Each algorithm is one class over the same slave layer (``orchestrator.slaves``), driven by
``orchestrator.master.Master``, which owns the life cycle, the status handling, the
recording and the loop over the steps. An algorithm sees the instances as *ops*: tuples,
resolved once, of the dll's own FMI functions and their argument packs (``Coupling``), and
the system-wide output buffer ``y`` (one slot per Real output; every output that feeds an
input is read into it after each step that changes it).

Gauss-Seidel (``GaussSeidel``, the default), one master step:
    the instances one after another in the stepping order (``orchestrator.schedule``), each:
    set its inputs from the latest outputs, doStep, read its connected outputs; so an
    instance stepped later receives the outputs at t_k+1 of the instances stepped before
    it. For Controller -> Quadrotor -> Controller the plant integrates with the forces at
    t_k, and the controller then steps with the plant state at t_k+1, which leaves its
    forces consistent at t_k+1.

Jacobi (``Jacobi``), one master step:
    (after the propagation at t_k) set the inputs of the instances without feedthrough from
    the outputs at t_k; doStep every instance over [t_k, t_k+1] (all inputs held at their
    t_k values); read the outputs of every instance that has an output independent of its
    inputs.

Both hold every input constant over the step (zero-order hold), so both are first order in
the step for smooth systems.

Predictor-corrector (``PredictorCorrector``), one master step:
    1. save the outputs y(t_k) and the FMU state of every *corrected* instance (one that has
       inputs, can get and set its FMU state, and is stepped every master step);
    2. predictor: a Gauss-Seidel sweep, which gives predicted outputs y^p(t_k+1);
    3. corrector, the same order: each corrected instance is set back to its state at t_k and
       stepped again with its inputs held at the mean of their values at t_k and t_k+1 (the
       latter from the instances corrected before it in this sweep, otherwise predicted), then
       gets its inputs at t_k+1 and has its outputs read; a feedthrough instance that is not
       corrected just gets its inputs at t_k+1 and has its outputs read.
    Holding the mean of the end values is the trapezoidal rule on the coupling: the hold
    error of each step becomes O(h^3) and the method second order. ``iterations`` > 1 repeats
    the corrector sweep (a fixed-point iteration of the implicit trapezoidal coupling).
    The difference y^c(t_k+1) - y^p(t_k+1) is the local error of the first-order predictor,
    the error estimate of the step (``error_norm``).

An instance with a step multiplier m > 1 (multi-rate, ``Slave.multiplier``) is stepped only at
the master steps that end on its own grid, from t_k+1 - m h over m h; between them its
outputs keep their values at its last grid point, and its inputs are not set. Its time is
thus never ahead of the master. A sampling block whose sample instants lie on that grid
(the Sensor at 100 Hz with m h = 10 ms) gives exactly the results of stepping it every
master step.
"""
from __future__ import annotations

import logging
from ctypes import byref

import numpy as np

log = logging.getLogger(__name__)

# op tuple fields (resolved once per instance by Coupling)
(SLAVE, SET_REAL, SET_ARGS, GET_REAL, GET_ARGS, DO_STEP, COMPONENT, TAIL, N_IN, IN_NP, IN_SRC, N_OUT, STOP,
 MULTIPLIER) = range(14)


class Coupling:
    """The run-time view of the instances that every algorithm steps.

    ``ops(names)``: per instance, in the order given, the tuple
    ``(slave, setReal, its arguments, getReal, its arguments (connected outputs), doStep,
    component, doStep's arguments after (component, t, h), n_in, input buffer, input sources,
    n_connected, terminateSimulation flag, multiplier)``; the functions are the dll's own, on
    which fmpy has set argtypes and restype.
    """

    def __init__(self, slaves: dict, y: np.ndarray, check, check_step, schedule, t0: float):
        self.slaves = slaves
        self.y = y
        self.check = check
        self.check_step = check_step
        self.schedule = schedule
        self.t0 = t0

    def ops(self, names) -> list[tuple]:
        ops = []
        for n in names:
            s = self.slaves[n]
            dll, api = s.fmu.dll, s.api
            ops.append((s, getattr(dll, api.set_real), s.set_args, getattr(dll, api.get_real),
                        s.get_connected_args, getattr(dll, api.do_step), s.fmu.component, s.step_tail,
                        s.n_in, s.in_np, s.in_src, s.n_connected, s.terminate_requested, s.multiplier))
        return ops

    def propagate(self, ops) -> None:
        """Set inputs and read outputs of the feedthrough instances (``ops``: the propagation order)."""
        y, take, check = self.y, np.take, self.check
        for s, set_real, set_args, get_real, get_args, _, _, _, n_in, in_np, in_src, n_out, _, _ in ops:
            if n_in:
                take(y, in_src, out=in_np, mode="clip")
                status = set_real(*set_args)
                if status:
                    check(status, s, s.api.set_real)
            if n_out:
                status = get_real(*get_args)
                if status:
                    check(status, s, s.api.get_real)


class GaussSeidel:
    """Sequential stepping in the schedule's order (see the module docstring)."""

    name = "gauss-seidel"

    def __init__(self, coupling: Coupling):
        self.coupling = coupling
        self.step_ops = coupling.ops(coupling.schedule.step_order)

    def step(self, t: float, h: float, k: int | None) -> None:
        """Advance every instance from t to t + h (``k``: the master step index; None: adaptive
        stepping, every instance stepped every step)."""
        self.sweep(t, h, k)

    def sweep(self, t: float, h: float, k: int | None) -> None:
        c = self.coupling
        y, take, check, check_step, t0 = c.y, np.take, c.check, c.check_step, c.t0
        for s, set_real, set_args, get_real, get_args, do_step, comp, tail, n_in, in_np, in_src, n_out, stop, m \
                in self.step_ops:
            if m != 1 and k is not None:
                if (k + 1) % m:
                    continue
                ts, hs = t0 + (k + 1 - m) * h, m * h
            else:
                ts, hs = t, h
            if n_in:
                take(y, in_src, out=in_np, mode="clip")
                status = set_real(*set_args)
                if status:
                    check(status, s, s.api.set_real)
            status = do_step(comp, ts, hs, *tail)
            if status or stop.value:
                check_step(status, s)
            if n_out:
                status = get_real(*get_args)
                if status:
                    check(status, s, s.api.get_real)


class Jacobi:
    """Parallel-style stepping: every instance with the inputs at t_k (see the module docstring)."""

    name = "jacobi"

    def __init__(self, coupling: Coupling):
        self.coupling = coupling
        sched = coupling.schedule
        step_ops = coupling.ops(sched.step_order)
        self.step_ops = step_ops
        # feedthrough instances get their inputs in the propagation
        self.set_before = [op for op in step_ops if op[SLAVE].name not in sched.propagation_order and op[N_IN]]
        self.read_after = [op for op in step_ops if op[SLAVE].name in sched.read_after_step and op[N_OUT]]

    def step(self, t: float, h: float, k: int | None) -> None:
        c = self.coupling
        y, take, check, check_step, t0 = c.y, np.take, c.check, c.check_step, c.t0

        def due(m):
            return m == 1 or k is None or (k + 1) % m == 0

        for s, set_real, set_args, _, _, _, _, _, _, in_np, in_src, _, _, m in self.set_before:
            if due(m):
                take(y, in_src, out=in_np, mode="clip")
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


def error_norm(corrected: np.ndarray, predicted: np.ndarray) -> float:
    """The error measure of one step: max_j |y^c_j - y^p_j| / (1 + |y^c_j|).

    Over the outputs j compared (the connected outputs of an instance, or of all): an absolute
    error where |y| < 1 and a relative one above, so that one tolerance serves outputs in m, rad
    and N alike (the ``atol = rtol = TOL`` convention of ODE solvers, with max instead of RMS).
    """
    if not len(corrected):
        return 0.0
    return float(np.max(np.abs(corrected - predicted) / (1.0 + np.abs(corrected))))


class PredictorCorrector(GaussSeidel):
    """Gauss-Seidel predictor, then a corrector from the saved FMU states with mean-held inputs."""

    name = "predictor-corrector"

    def __init__(self, coupling: Coupling, iterations: int = 1):
        super().__init__(coupling)
        if iterations < 1:
            raise ValueError(f"predictor-corrector: iterations must be >= 1, got {iterations}")
        self.iterations = iterations
        slaves = coupling.slaves
        self.corrected = [op for op in self.step_ops
                          if op[N_IN] and op[SLAVE].can_get_and_set_state and op[MULTIPLIER] == 1]
        corrected = {op[SLAVE].name for op in self.corrected}
        self.uncorrected = [op[SLAVE].name for op in self.step_ops
                            if op[N_IN] and op[SLAVE].name not in corrected]
        for name in self.uncorrected:
            s = slaves[name]
            why = ("its FMU cannot get and set its state (canGetAndSetFMUstate is not true)"
                   if not s.can_get_and_set_state else f"it has a step multiplier of {s.multiplier}")
            log.warning("predictor-corrector: %s is stepped once, not corrected, because %s; the order "
                        "drops to 1 on the loops through it", name, why)
        self.state_calls = {op[SLAVE].name: op[SLAVE].state_functions() for op in self.corrected}
        self.y0 = np.empty_like(coupling.y)
        self.yp = np.empty_like(coupling.y)
        self.mean = np.empty_like(coupling.y)
        # per instance: the slice of y holding its connected outputs (for the error estimate)
        self.segments = {n: slice(s.offset, s.offset + s.n_connected) for n, s in slaves.items()}
        self.error_max = {n: 0.0 for n in slaves}
        self.error_sq = {n: 0.0 for n in slaves}
        self.error_steps = 0
        self.last_error = 0.0
        self.last_errors: dict[str, float] = {}

    def save_states(self, ops) -> None:
        check = self.coupling.check
        for op in ops:
            s = op[SLAVE]
            get = self.state_calls[s.name][0] if s.name in self.state_calls else s.state_functions()[0]
            status = get(op[COMPONENT], byref(s.fmu_state))
            if status:
                check(status, s, "fmi2GetFMUstate" if s.api.fmi == 2 else "fmi3GetFMUState")

    def restore_states(self, ops) -> None:
        check = self.coupling.check
        for op in ops:
            s = op[SLAVE]
            put = self.state_calls[s.name][1] if s.name in self.state_calls else s.state_functions()[1]
            status = put(op[COMPONENT], s.fmu_state)
            if status:
                check(status, s, "fmi2SetFMUstate" if s.api.fmi == 2 else "fmi3SetFMUState")

    def step(self, t: float, h: float, k: int | None) -> None:
        c = self.coupling
        y, y0, mean, take, check, check_step = c.y, self.y0, self.mean, np.take, c.check, c.check_step
        corrected = self.corrected
        y0[:] = y
        self.save_states(corrected)
        self.sweep(t, h, k)
        self.yp[:] = y
        restore = self.restore_states
        for _ in range(self.iterations):
            np.add(y0, y, out=mean)
            mean *= 0.5
            for op in self.step_ops:
                s, set_real, set_args, get_real, get_args, do_step, comp, tail, n_in, in_np, in_src, n_out, stop, m = op
                if m != 1 and k is not None and (k + 1) % m:
                    continue
                if s.name in self.state_calls:
                    restore((op,))
                    take(mean, in_src, out=in_np, mode="clip")
                    status = set_real(*set_args)
                    if status:
                        check(status, s, s.api.set_real)
                    status = do_step(comp, t, h, *tail)
                    if status or stop.value:
                        check_step(status, s)
                    if s.instance.feedthrough:
                        take(y, in_src, out=in_np, mode="clip")
                        status = set_real(*set_args)
                        if status:
                            check(status, s, s.api.set_real)
                elif n_in and s.instance.feedthrough:
                    take(y, in_src, out=in_np, mode="clip")
                    status = set_real(*set_args)
                    if status:
                        check(status, s, s.api.set_real)
                else:
                    continue
                if n_out:
                    status = get_real(*get_args)
                    if status:
                        check(status, s, s.api.get_real)
                    # later instances in this sweep hold the mean with the corrected values
                    seg = self.segments[s.name]
                    mean[seg] = 0.5 * (y0[seg] + y[seg])
        self._estimate()

    def _estimate(self) -> None:
        """The error estimate of the step just taken, per instance and overall."""
        y, yp = self.coupling.y, self.yp
        worst = 0.0
        errors = self.last_errors
        for name, seg in self.segments.items():
            e = error_norm(y[seg], yp[seg])
            errors[name] = e
            if e > self.error_max[name]:
                self.error_max[name] = e
            self.error_sq[name] += e * e
            if e > worst:
                worst = e
        self.error_steps += 1
        self.last_error = worst

    def error_metrics(self) -> dict:
        """Per instance, max and RMS over the run of the step's error estimate (``error_norm``)."""
        n = max(1, self.error_steps)
        return {name: {"max": self.error_max[name], "rms": (self.error_sq[name] / n) ** 0.5}
                for name in self.segments}


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi, "predictor-corrector": PredictorCorrector}
