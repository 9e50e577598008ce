"""Co-simulation master on fmpy's FMU2Slave and FMU3Slave (FMI 2.0 and 3.0 Co-Simulation).

Life cycle of every instance: extract, instantiate, setupExperiment, enterInitializationMode,
set parameters and input start values, exitInitializationMode, read outputs; then the
stepping loop; then terminate, freeInstance and removal of the extracted folder, on every
exit path (normal end, FMU error, Python exception, Ctrl-C).

Layers: ``orchestrator.slaves`` (one FMU instance: the ctypes FMI calls, buffers, FMU
states, clean-up), ``orchestrator.system.graph`` (the calling order), ``orchestrator.algorithms``
(Gauss-Seidel, Jacobi, predictor-corrector: one communication step each), and this module:
the run (life cycle, status handling, recording, the loop over the steps, step-size
control, profiling).

FMI 2.0 and FMI 3.0 instances can be mixed; each instance's version comes from its
modelDescription (``fmiVersion``) and fixes, at load time, which C functions and argument
packs it is driven with (``slaves.Slave.bind``), so the stepping loop is the same for both.
FMI 3.0 differences handled here: the start and stop time go to
fmi3EnterInitializationMode (there is no setupExperiment); instances are created with
eventModeUsed and earlyReturnAllowed false; Integer
parameters are Int32 and Enumerations Int64. pythonfmu3 ignores the start time given to
fmi3EnterInitializationMode and takes it from the first fmi3DoStep
(``fmus/fmu_support3.py``): for a start time other than 0 the outputs recorded at the start
time are those for t = 0.

Fixed step: time is counted in whole master steps, t_k = start_time + k * step, never
accumulated. At t_k the feedthrough instances are propagated when needed (at the start
time only, for Gauss-Seidel when its sweep leaves every output consistent, as for the
project's loops; before each record otherwise), the outputs that are only recorded are
read at recording instants, then the algorithm advances every instance to t_k+1.

What crosses the FMI boundary: after each step only the outputs that feed an input
(``Slave.n_connected``); the outputs that are only recorded, at the recording instants; the
others at initialization only. Outputs of the other FMI types (Integer, Boolean, String,
Enumeration, FMI 3.0 Float32 and Int8 .. UInt64) that are connected or recorded move in their own
C types (``slaves.TypedValues``): after each step if one of the instance's feeds an input, and at
the recording instants, where the recorded ones are copied into float64 slots of ``y`` after the
Real outputs (``Results.types`` keeps their type). docs/fmi-support.md lists what is supported.

Step-size control (``experiment.tolerance``, predictor-corrector only): the step adapts
within [min_step, max_step] so that the error estimate of each step
(``algorithms.error_norm``, max over every connected output of |y^c - y^p| / (1 + |y^c|))
stays under the tolerance: h_new = h * min(2, max(0.2, 0.9 * (tol / est)^(1/(p+1)))), where
the estimate is the predictor's local error, O(h^(p+1)), p = 2 for the extrapolated predictor
and 1 for the Gauss-Seidel one. A step whose estimate exceeds the tolerance is
rejected: every instance is set back to its FMU state at t_k and the step is repeated with
the smaller h (which needs every instance to get and set its state). Steps end exactly on
the recording instants (start_time + j * output_interval) and on the grid of every instance
with its own communication step (the sample instants of a sampling block). The steps taken
are kept (``Master.step_log``) and written as steps.csv.

FMU-requested termination (FMI 2.0: fmi2DoStep returns fmi2Discard and
fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3.0: fmi3DoStep sets terminateSimulation) ends
the run normally, not as a failure (``slaves.Slave.requested_termination``): every output is read
once more, a last row is recorded at the FMU's last successful time (each instance's latest
outputs: under Gauss-Seidel the instances stepped before it stand at t_k+1, the later ones at t_k),
every instance is terminated, and the results have status ``terminated`` and
``metrics["termination"]`` = {instance, time_s}. A Discard without the terminated flag is a
failure as any other.

Every FMI status is checked: a warning is logged (with instance and time), discard/error/
fatal stop the run with a SimulationError naming instance, call, simulation time and the
FMU's log message; the results recorded up to then are kept (``SimulationError.results``)
and written.
"""
from __future__ import annotations

import logging
import math
import time as _time
from ctypes import c_double, c_uint
from pathlib import Path
from typing import Callable

import numpy as np
from fmpy.fmi1 import FMICallException

from . import fmi_logging
from .algorithms import ALGORITHMS, Coupling, PredictorCorrector
from .recorder import Recorder, Results, add_domain_metrics
from .system import Schedule, plan_schedule
from .slaves import (_FMI2, _MAX_WARNINGS_LOGGED, STATUS_NAMES, STATUS_NAMES_3, SimulationError, Slave,  # noqa: F401
                     Termination, _Slave)
from .system import System

log = logging.getLogger(__name__)

__all__ = ["Master", "Schedule", "SimulationError", "Termination", "plan_schedule", "run"]


# --------------------------------------------------------------------------- master

class Master:
    """Runs one System. Use as a context manager, or through ``run()``::

        with Master(system) as master:
            results = master.run()
    """

    def __init__(self, system: System, *, progress: Callable[[float], None] | None = None,
                 schedule: Schedule | None = None, profile: bool = False, read_all_outputs: bool = False,
                 on_step: Callable[[float, "Master"], None] | None = None):
        self.system = system
        self.experiment = system.experiment
        self.schedule = schedule or plan_schedule(system)
        self.progress = progress
        self.on_step = on_step          # called with (t, self) at every communication point, after recording
        self.profile = profile
        self.read_all_outputs = read_all_outputs
        self.k = 0                      # current master step (the communication point t_k)
        self._adaptive_time: float | None = None    # the communication point, under step-size control
        self.steps_done = 0
        self.simulated_time = 0.0
        self.warning_count = 0
        self.stepping_wall_time = 0.0
        self.algorithm = None
        self.step_log: list[tuple[float, float, float]] = []   # (t_start, h, error estimate) of accepted steps
        self.rejected_steps = 0
        self.profile_data: dict | None = None
        self.termination: Termination | None = None     # set when an FMU asked to end the simulation

        # system-wide output buffer, one slot per Real output; per instance the connected outputs
        # first, then those only recorded, then the rest (see slaves.Slave)
        names = list(system.instances)
        connected = {(c.source, c.source_variable) for c in system.connections}
        recorded = {tuple(c.split(".", 1)) for c in system.recorded}
        n_total = sum(len(system.instances[n].real_outputs) for n in names)
        # non-Real outputs that are recorded get a float64 slot after the Real ones (a copy, made at
        # recording instants); the values that cross connections stay in their own C types
        typed_recorded = [(n, o) for n, o in (tuple(c.split(".", 1)) for c in system.recorded)
                          if system.instances[n].variables[o].type != "Real"]
        self.y = (c_double * max(1, n_total + len(typed_recorded)))()
        self.y_np = np.frombuffer(self.y, dtype=np.float64)
        self.slaves: dict[str, Slave] = {}
        index: dict[tuple[str, str], int] = {}
        offset = 0
        for n in names:
            inst = system.instances[n]
            outs = inst.real_outputs
            conn = [o for o in outs if (n, o) in connected]
            rec = [o for o in outs if (n, o) not in connected and (n, o) in recorded]
            rest = [o for o in outs if (n, o) not in connected and (n, o) not in recorded]
            slave = Slave(n, inst, self.y, offset, conn + rec + rest, len(conn), len(rec),
                          getattr(inst, "multiplier", 1))
            for j, o in enumerate(slave.output_names):
                index[(n, o)] = offset + j
            offset += slave.n_out
            self.slaves[n] = slave
        self.output_index = index
        typed = self._typed_connections(connected, recorded)
        for n, slave in self.slaves.items():
            conns = [c for c in system.connections if c.target == n and c not in typed]
            slave.connect_inputs([c.target_variable for c in conns],
                                 [index[(c.source, c.source_variable)] for c in conns])
        self._typed_records = []          # (TypedValues, positions in it, slots in y) per recorded type group
        for j, (n, o) in enumerate(typed_recorded):
            index[(n, o)] = n_total + j
            port, position = typed[(n, o)]
            if not self._typed_records or self._typed_records[-1][0] is not port:
                self._typed_records.append((port, [], []))
            self._typed_records[-1][1].append(position)
            self._typed_records[-1][2].append(n_total + j)
        self._typed_records = [(port, np.array(pos, dtype=np.intp), np.array(slots, dtype=np.intp))
                               for port, pos, slots in self._typed_records]

        columns = system.recorded
        types = {c: system.instances[n].variables[o].type for c, (n, o) in
                 ((c, tuple(c.split(".", 1))) for c in columns)}
        self.recorder = Recorder(columns, self.y_np, [index[tuple(c.split(".", 1))] for c in columns],
                                 self._n_records() + 1,    # + the row of an FMU-requested end
                                 types={c: t for c, t in types.items() if t != "Real"})

    def _typed_connections(self, connected: set, recorded: set) -> dict:
        """Set up the non-Real outputs that are connected or recorded (``slaves.TypedValues``, one per
        instance and type) and the non-Real inputs with their sources; returns
        {(instance, output): (TypedValues, position)} plus {connection: None} for the typed connections."""
        system = self.system
        where: dict = {}
        for n, slave in self.slaves.items():
            by_type: dict[str, list[str]] = {}
            for o in system.instances[n].outputs:
                kind = system.instances[n].variables[o].type
                if kind != "Real" and ((n, o) in connected or (n, o) in recorded):
                    by_type.setdefault(kind, []).append(o)
            feeds = any((n, o) in connected for names in by_type.values() for o in names)
            for o, port in slave.add_typed_outputs(by_type, feeds).items():
                where[(n, o)] = port
        for n, slave in self.slaves.items():
            by_type: dict[str, list] = {}
            for c in system.connections:
                if c.target == n and (c.source, c.source_variable) in where:
                    kind = system.instances[n].variables[c.target_variable].type
                    by_type.setdefault(kind, []).append(c)
                    where[c] = None
            for kind, conns in by_type.items():
                slave.connect_typed_inputs(kind, [c.target_variable for c in conns],
                                           [where[(c.source, c.source_variable)] for c in conns])
        return where

    def _n_records(self) -> int:
        exp = self.experiment
        if getattr(exp, "tolerance", None) is not None:
            return len(self._record_times())
        n, m = exp.n_steps, exp.steps_per_output
        return n // m + 1 + (1 if n % m else 0)

    def _record_times(self) -> np.ndarray:
        """Recording instants under step-size control: start_time + j * output_interval, and the stop time."""
        exp = self.experiment
        interval = exp.output_interval or exp.step
        n = int(math.floor((exp.stop_time - exp.start_time) / interval + 1e-9))
        times = [exp.start_time + j * interval for j in range(n + 1)]
        if exp.stop_time - times[-1] > 1e-9 * interval:
            times.append(exp.stop_time)
        return np.array(times)

    @property
    def time(self) -> float:
        """Simulation time of the current communication point, s."""
        if self._adaptive_time is not None:
            return self._adaptive_time
        return self.experiment.start_time + self.k * self.experiment.step

    # ------------------------------------------------------------------ FMU log and status

    def _fmu_log(self, name: str, status: int, category: str, text: str) -> None:
        # called (through fmi_logging) from C: must never raise
        try:
            slave = self.slaves.get(name)
            label = (slave.api if slave is not None else _FMI2).status_name(status)
            if status >= 2 and slave is not None:
                # reported once, by the SimulationError of the failing call (or at the end of the run)
                slave.errors.append(f"{text}")
                log.debug("%s at t = %.6g s [%s]: %s", name, self.time, label, text)
                return
            if status == 1:
                self.warning_count += 1
                if slave is not None:
                    slave.messages.append(text)
                    slave.logged += 1
                    if slave.logged > _MAX_WARNINGS_LOGGED:
                        if slave.logged == _MAX_WARNINGS_LOGGED + 1:
                            log.warning("%s: further FMU warnings are counted, not shown", name)
                        return
            level = logging.DEBUG if status == 0 else logging.WARNING if status == 1 else logging.ERROR
            log.log(level, "%s at t = %.6g s [%s]: %s", name, self.time, label, text)
        except Exception:   # pragma: no cover - defensive
            pass

    def _report_logged_errors(self) -> None:
        """Error messages of FMUs whose calls still returned OK (none of them failed)."""
        for slave in self.slaves.values():
            for text in slave.errors:
                log.error("%s logged an error: %s", slave.name, text)
            slave.errors.clear()

    def _check(self, status: int, slave: Slave, call: str) -> None:
        """Handle a non-OK status: log a warning, raise SimulationError for anything worse."""
        api = slave.api
        if status == 1:
            self.warning_count += 1
            slave.logged += 1
            if slave.logged <= _MAX_WARNINGS_LOGGED:
                log.warning("%s: %s returned %s at t = %.6g s", slave.name, call, api.status_name(1), self.time)
            return
        slave.state = {2: "discarded", 4: "fatal"}.get(status, "error")
        said = " | ".join(slave.errors or slave.messages)
        slave.errors.clear()
        raise SimulationError(slave.name, call, self.time, api.status_name(status), said)

    def _check_step(self, status: int, slave: Slave) -> None:
        """A doStep that returned non-OK, or (FMI 3.0) asked to end the simulation: raise Termination
        if the FMU asks to end the simulation (``Slave.requested_termination``), else handle the status
        as ``_check`` does (FMI 3.0 terminateSimulation with Error or Fatal: a SimulationError)."""
        if status >= 2 or slave.terminate_requested.value:
            end = slave.requested_termination(status)
            if end is not None:
                if status == 2:
                    slave.state = "discarded"      # terminate and freeInstance are allowed (close)
                raise Termination(slave.name, end)
        if slave.terminate_requested.value:
            label = f"{slave.api.status_name(status)} with terminateSimulation = true"
            if status >= 2:
                slave.state = {2: "discarded", 4: "fatal"}.get(status, "error")
            said = " | ".join(slave.errors or slave.messages) or "the FMU asked to end the simulation"
            slave.errors.clear()
            raise SimulationError(slave.name, slave.api.do_step, self.time, label, said)
        self._check(status, slave, slave.api.do_step)

    def _call(self, slave: Slave, call: str, function, *args):
        """An initialization-time FMI call through fmpy (which raises on error)."""
        try:
            status = function(*args)
        except FMICallException as exc:
            status = exc.status
        if status:
            self._check(status, slave, call)

    # ------------------------------------------------------------------ life cycle

    def __enter__(self) -> "Master":
        try:
            self.instantiate()
            self.initialize()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def instantiate(self) -> None:
        """Extract every FMU and instantiate it."""
        for name, slave in self.slaves.items():
            try:
                slave.load()
            except Exception as exc:
                raise SimulationError(name, "loading the shared library", None, "failed", str(exc)) from None
            try:
                fmi_logging.add_handler(name, self._fmu_log)
                slave.instantiate()
            except Exception:
                raise SimulationError(name, slave.api.instantiate, None, "NULL",
                                      " | ".join(slave.errors or slave.messages)) from None
            slave.state = "instantiated"
            slave.bind()

    def initialize(self) -> None:
        """setupExperiment, initialization mode with parameters and start values, exit; read outputs."""
        exp = self.experiment
        for slave in self.slaves.values():
            fmu, api = slave.fmu, slave.api
            if api.fmi == 2:
                self._call(slave, "fmi2SetupExperiment", fmu.fmi2SetupExperiment,
                           fmu.component, 0, 0.0, exp.start_time, 1, exp.stop_time)
                self._call(slave, api.enter_initialization, fmu.fmi2EnterInitializationMode, fmu.component)
            else:   # (toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)
                self._call(slave, api.enter_initialization, fmu.fmi3EnterInitializationMode,
                           fmu.component, False, 0.0, exp.start_time, True, exp.stop_time)
            values = dict(slave.instance.start_values)
            values.update(slave.instance.parameters)
            self._set_values(slave, values)
        for slave in self.slaves.values():
            api = slave.api
            self._call(slave, api.exit_initialization, getattr(slave.fmu, api.exit_initialization),
                       slave.fmu.component)
            slave.state = "initialized"
        for slave in self.slaves.values():
            if slave.n_out:
                self._call(slave, slave.api.get_real, getattr(slave.fmu, slave.api.get_real), *slave.get_args)

    def _set_values(self, slave: Slave, values: dict) -> None:
        """Set parameters and start values (validated by load_system), one call per type."""
        fmu, api = slave.fmu, slave.api
        by_type: dict[str, list] = {}
        for name, value in values.items():
            var = slave.instance.variables[name]
            by_type.setdefault(var.type, []).append((var.value_reference, value))
        for kind, pairs in by_type.items():
            n = len(pairs)
            setter, ctype = api.setters[kind]
            if kind in ("Real", "Float32"):
                items = [float(p[1]) for p in pairs]
            elif kind == "Boolean":
                items = [1 if p[1] else 0 for p in pairs]
            elif kind == "String":
                items = [str(p[1]).encode() for p in pairs]
            else:
                items = [int(p[1]) for p in pairs]
            args = (fmu.component, (c_uint * n)(*[p[0] for p in pairs]), n, (ctype * n)(*items))
            self._call(slave, setter, getattr(fmu, setter), *(args + (n,) if api.with_counts else args))

    def close(self) -> None:
        """terminate + freeInstance + remove the extracted folder of every instance."""
        for name, slave in self.slaves.items():
            slave.close()
            fmi_logging.remove_handler(name, self._fmu_log)

    # ------------------------------------------------------------------ stepping

    def _make_algorithm(self):
        exp = self.experiment
        name = self.schedule.algorithm
        coupling = Coupling(self.slaves, self.y_np, self._check, self._check_step, self.schedule, exp.start_time,
                            read_all_outputs=self.read_all_outputs)
        if self.profile:
            coupling = _profiled(coupling, self)
        if name == "predictor-corrector":
            return PredictorCorrector(coupling, iterations=exp.corrector_iterations, predictor=exp.predictor)
        return ALGORITHMS[name](coupling)

    def _read_recorded(self) -> None:
        """Read the outputs that are recorded but feed no input (before a record); copy the recorded
        non-Real ones (read anew) into their slots of ``y``."""
        check = self._check
        for s in self._recorded_readers:
            status = s[1](*s[2])
            if status:
                check(status, s[0], s[0].api.get_real)
        if self._typed_records:
            self._read_typed_recorded()

    def _read_typed_recorded(self) -> None:
        y = self.y_np
        for port, positions, slots in self._typed_records:
            status = port.read()
            if status:
                self._check(status, self._owner[id(port)], port.call)
            y[slots] = port.np_values[positions]

    def run(self) -> Results:
        """Step from start_time to stop_time; return the Results (raise SimulationError on FMU failure,
        with the results so far attached)."""
        exp = self.experiment
        self.algorithm = algorithm = self._make_algorithm()
        coupling = algorithm.coupling
        self._recorded_readers = [(s, getattr(s.fmu.dll, s.api.get_real), s.get_recorded_args)
                                  for s in self.slaves.values() if s.n_recorded]
        self._owner = {id(p): s for s in self.slaves.values() for p in s.typed_outputs}
        self._propagation = coupling.ops(self.schedule.propagation_order) * self.schedule.propagation_passes
        wall0 = _time.perf_counter()
        try:
            if getattr(exp, "tolerance", None) is not None:
                self._run_adaptive(algorithm)
            else:
                self._run_fixed(algorithm)
        except Termination as end:
            self._end_requested(end)
        finally:
            self.stepping_wall_time = _time.perf_counter() - wall0
            if self.profile:
                self.profile_data = _profile_summary(coupling, self.stepping_wall_time)
        end = self.termination
        if self.progress is not None:
            self.progress(exp.stop_time if end is None else end.time)
        for slave in self.slaves.values():
            fmu, api = slave.fmu, slave.api
            self._call(slave, api.terminate, getattr(fmu, api.terminate), fmu.component)
            slave.state = "terminated"
        self._report_logged_errors()
        if end is None:
            return self.results("completed")
        return self.results("terminated")

    def _end_requested(self, end: Termination) -> None:
        """An FMU asked to end the simulation (see the module docstring): read every output, record
        the row at its last successful time, note it."""
        self.termination = end
        log.info("%s", end)
        for slave in self.slaves.values():
            if slave.n_out:
                status = getattr(slave.fmu.dll, slave.api.get_real)(*slave.get_args)
                if status:
                    self._check(status, slave, slave.api.get_real)
        if self._typed_records:
            self._read_typed_recorded()
        recorder = self.recorder
        if recorder.n == 0 or end.time > recorder.time[recorder.n - 1]:
            recorder.record(end.time)
        self.simulated_time = end.time - self.experiment.start_time

    def _run_fixed(self, algorithm) -> None:
        exp = self.experiment
        t0, h, n_steps, every = exp.start_time, exp.step, exp.n_steps, exp.steps_per_output
        record, read_recorded = self.recorder.record, self._read_recorded
        propagate, propagation = algorithm.coupling.propagate, self._propagation
        propagate_each = self.schedule.propagate_each_step
        step = algorithm.step
        progress = self.progress
        on_step = self.on_step
        progress_every = max(1, n_steps // 500)
        k = 0
        while True:
            self.k = k
            t = t0 + k * h
            if k == 0 or propagate_each:
                propagate(propagation, k)
            if k % every == 0 or k == n_steps:
                read_recorded()
                record(t)
            if on_step is not None:
                on_step(t, self)
            if progress is not None and k % progress_every == 0:
                progress(t)
            if k == n_steps:
                break
            step(t, h, k)
            k += 1
            self.steps_done = k
            self.simulated_time = k * h

    def _run_adaptive(self, algorithm) -> None:
        """Step-size control on the predictor-corrector's error estimate (see the module docstring)."""
        exp = self.experiment
        if not isinstance(algorithm, PredictorCorrector):
            raise ValueError("step-size control (tolerance) needs the predictor-corrector algorithm")
        if not algorithm.iterations:
            raise ValueError("step-size control needs an error estimate: corrector_iterations >= 1")
        tol = exp.tolerance
        exponent = 1.0 / (algorithm.order + 1)     # the estimate is the predictor's local error, O(h^(order+1))
        h_min = exp.min_step if getattr(exp, "min_step", None) else exp.step * 1e-3
        h_max = exp.max_step if getattr(exp, "max_step", None) else (exp.output_interval or exp.step)
        t0, t_end = exp.start_time, exp.stop_time
        record_times = self._record_times()
        # instants every step must land on: recording instants and each instance's own grid
        events = set(record_times.tolist())
        for s in self.slaves.values():
            if s.multiplier != 1:
                period = s.multiplier * exp.step
                n = int(math.floor((t_end - t0) / period + 1e-9))
                events.update(t0 + j * period for j in range(n + 1))
        events = np.array(sorted(events))
        every_op = algorithm.coupling.ops(list(self.slaves))
        rollback = all(s.can_get_and_set_state for s in self.slaves.values())
        if not rollback:
            log.warning("step-size control: %s cannot get and set its FMU state (canGetAndSetFMUstate), so no "
                        "step can be rejected; the step only adapts for the next one",
                        ", ".join(n for n, s in self.slaves.items() if not s.can_get_and_set_state))
        record, read_recorded = self.recorder.record, self._read_recorded
        propagate, propagation = algorithm.coupling.propagate, self._propagation
        progress = self.progress
        on_step = self.on_step
        y, y_saved = self.y_np, np.empty_like(self.y_np)
        typed_ports = [p for s in self.slaves.values() for p in s.typed_outputs]
        typed_saved: list = []
        t, h = t0, min(exp.step, h_max)
        self._adaptive_time = t
        propagate(propagation)
        read_recorded()
        record(t)
        if on_step is not None:
            on_step(t, self)
        next_record, next_event = 1, 1
        while next_record < len(record_times):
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
            if est > tol and h_try > h_min * (1.0 + 1e-9) and rollback:
                algorithm.restore_states(every_op)
                y[:] = y_saved
                for p, saved in zip(typed_ports, typed_saved):
                    p.restore(saved)
                self.rejected_steps += 1
                h = max(h_min, h_try * max(0.2, 0.9 * (tol / est) ** exponent))
                continue
            algorithm.accept()
            self.step_log.append((t, h_try, est))
            t = target if h_try == remaining else t + h_try
            self._adaptive_time = t
            self.steps_done += 1
            self.simulated_time = t - t0
            if self.schedule.propagate_each_step:
                propagate(propagation)
            if abs(t - record_times[next_record]) <= 1e-9 * max(1.0, abs(t)):
                read_recorded()
                record(record_times[next_record])
                next_record += 1
                if progress is not None:
                    progress(t)
            if on_step is not None:
                on_step(t, self)
            factor = 2.0 if est == 0.0 else min(2.0, max(0.2, 0.9 * (tol / est) ** exponent))
            h = min(h_max, max(h_min, h_try * factor))

    def results(self, status: str, error: str | None = None) -> Results:
        """The recorded results so far, with the generic run metrics."""
        exp = self.experiment
        simulated = self.simulated_time
        wall = self.stepping_wall_time
        metrics = {
            "scenario": self.system.name,
            "status": status,
            "error": error,
            "algorithm": self.schedule.algorithm,
            "step_s": exp.step,
            "start_time_s": exp.start_time,
            "stop_time_s": exp.stop_time,
            "master_steps": self.steps_done,
            "simulated_time_s": simulated,
            "stepping_wall_time_s": wall,
            "sim_seconds_per_wall_second": simulated / wall if wall > 0 else None,
            "fmu_warnings": self.warning_count,
            "step_order": self.schedule.step_order,
            "fmi_versions": {name: f"{slave.api.fmi}.0" for name, slave in self.slaves.items()},
            "parameters": self.system.parameter_values,
        }
        multipliers = {name: s.multiplier for name, s in self.slaves.items() if s.multiplier != 1}
        if multipliers:
            metrics["step_multipliers"] = multipliers
        algorithm = self.algorithm
        if isinstance(algorithm, PredictorCorrector):
            metrics["predictor_corrector"] = {
                "corrector_iterations": algorithm.iterations,
                "corrected": [op[0].name for op in algorithm.corrected],
                "not_corrected": algorithm.uncorrected,
                "error_estimate": algorithm.error_metrics(),
                "error_norm": "max over connected outputs of |y_corrected - y_predicted| / (1 + |y_corrected|)",
            }
        if getattr(exp, "tolerance", None) is not None:
            sizes = np.array([h for _, h, _ in self.step_log]) if self.step_log else np.zeros(0)
            metrics["step_size_control"] = {
                "tolerance": exp.tolerance,
                "accepted_steps": len(self.step_log),
                "rejected_steps": self.rejected_steps,
                "min_step_s": float(sizes.min()) if len(sizes) else None,
                "max_step_s": float(sizes.max()) if len(sizes) else None,
                "mean_step_s": float(sizes.mean()) if len(sizes) else None,
            }
        if self.termination is not None:
            metrics["termination"] = {"instance": self.termination.instance, "time_s": self.termination.time}
        if self.profile_data is not None:
            metrics["profile"] = self.profile_data
        results = self.recorder.results(metrics)
        if self.step_log:
            results.step_log = np.array(self.step_log)
        return results


def run(system: System, *, out_dir: str | Path | None = None,
        progress: Callable[[float], None] | None = None, profile: bool = False,
        on_step: Callable[[float, Master], None] | None = None) -> Results:
    """Run ``system`` and return its Results; write them into ``out_dir`` if given.

    system      a validated System (``load_system``)
    out_dir     folder for results.csv and metrics.json (created); written also when the run fails
    progress    called with the simulation time (s) now and then, and at the end
    profile     time every FMI call per instance (``metrics["profile"]``; slows the run a little)
    on_step     called with (t, master) at every communication point (every accepted step, t_0
                included), right after the recording (``master.recorder`` holds the rows so far);
                used by the real-time pacing and the live view (``orchestrator.realtime``, ``live``)

    On an FMU failure raises SimulationError (``.results``: what was recorded up to then,
    already written, with ``metrics["failure"]`` = instance, call, time_s, status and
    fmu_message of the error); on Ctrl-C writes the results so far and re-raises KeyboardInterrupt.
    """
    wall0 = _time.perf_counter()
    master = Master(system, progress=progress, profile=profile, on_step=on_step)
    error: BaseException | None = None
    try:
        with master:
            results = master.run()
    except SimulationError as exc:
        error = exc
        results = master.results("failed", str(exc))
        # the same facts as the exception, structured, for sweeps and reports read from metrics.json
        results.metrics["failure"] = {"instance": exc.instance, "call": exc.call, "time_s": exc.time,
                                      "status": exc.status, "fmu_message": exc.fmu_message}
    except KeyboardInterrupt as exc:     # Ctrl-C, or SIGTERM / SIGHUP as signals.Interrupted
        error = exc
        name = getattr(exc, "signal_name", "SIGINT")
        results = master.results("interrupted", f"interrupted by {name}")
        results.metrics["signal"] = name
    results.metrics["wall_time_s"] = _time.perf_counter() - wall0
    add_domain_metrics(results, system)
    if out_dir is not None:
        results.write(out_dir)
        step_log = getattr(results, "step_log", None)
        if step_log is not None:
            np.savetxt(Path(out_dir) / "steps.csv", step_log, delimiter=",", fmt="%.17g",
                       header="t_start,step,error_estimate", comments="")
    if isinstance(error, SimulationError):
        error.results = results
        raise error
    if error is not None:
        raise error
    return results


# --------------------------------------------------------------------------- profiling

def _timed(function, cell: list, index: int):
    """``function`` wrapped to add its wall time to ``cell[index]`` (the wrapper's own cost included)."""
    clock = _time.perf_counter

    def timed(*args):
        t = clock()
        status = function(*args)
        cell[index] += clock() - t
        cell[3] += 1
        return status
    return timed


class _profiled(Coupling):
    """A Coupling whose ops time their FMI calls per instance: [set_s, do_step_s, get_s, calls]."""

    def __init__(self, coupling: Coupling, master: Master):
        super().__init__(coupling.slaves, coupling.y, coupling.check, coupling.check_step,
                         coupling.schedule, coupling.t0, coupling.read_all_outputs)
        self.cells = {name: [0.0, 0.0, 0.0, 0] for name in coupling.slaves}
        self._ops_of = {}
        master._timed_cells = self.cells

    def ops(self, names) -> list[tuple]:
        ops = []
        for op in super().ops(names):
            name = op[0].name
            if name not in self._ops_of:
                cell = self.cells[name]
                self._ops_of[name] = (_timed(op[1], cell, 0), _timed(op[5], cell, 1), _timed(op[3], cell, 2))
            set_real, do_step, get_real = self._ops_of[name]
            ops.append(op[:1] + (set_real, op[2], get_real, op[4], do_step) + op[6:])
        return ops


def _profile_summary(coupling, total: float) -> dict:
    cells = getattr(coupling, "cells", {})
    instances = {name: {"set_s": c[0], "do_step_s": c[1], "get_s": c[2], "calls": c[3]} for name, c in cells.items()}
    inside = sum(c[0] + c[1] + c[2] for c in cells.values())
    return {"instances": instances, "master_s": max(0.0, total - inside), "total_s": total,
            "note": "FMI calls of the stepping loop (FMU state calls of the predictor-corrector and the reads "
                    "of recorded-only outputs count to the master); each call's timer is in its instance's share"}
