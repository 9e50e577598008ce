"""The co-simulation master: the life cycle of a run and its fixed-step loop.

Life cycle of every instance: extract, instantiate, setupExperiment, enterInitializationMode,
set parameters and input start values, exitInitializationMode, read outputs; then the
stepping loop; then terminate, freeInstance and removal of the extracted folder, on every
exit path (normal end, FMU error, Python exception, Ctrl-C).

Layers, lowest first: ``orchestrator.fmi.slaves`` (the FMI layer: one FMU instance, its
ctypes FMI calls, buffers, FMU states, clean-up), ``orchestrator.fmi.call_status`` (the status of
every call and the FMUs' log messages), ``orchestrator.system.graph`` (the calling order),
``orchestrator.master.buffers`` (the output buffer and the wiring of the instances to it),
``orchestrator.master.algorithms`` (Gauss-Seidel, Jacobi, predictor-corrector: one communication
step each), ``orchestrator.master.step_control`` (the loop under step-size control),
``orchestrator.master.profiling``, ``orchestrator.master.run_metrics``, and this module: the run (life
cycle, recording, the fixed-step loop).

FMI 2.0 and FMI 3.0 instances can be mixed; each instance's version comes from its
modelDescription (``fmiVersion``) and fixes, at load time, which C functions and argument
packs it is driven with (``fmi.slaves.Slave.bind``), so the stepping loop is the same for both.
FMI 3.0 differences handled here: the start and stop time go to fmi3EnterInitializationMode
(there is no setupExperiment); instances are created with eventModeUsed and
earlyReturnAllowed false; Integer parameters are Int32 and Enumerations Int64. pythonfmu3
ignores the start time given to fmi3EnterInitializationMode and takes it from the first
fmi3DoStep (``fmus/fmu_support3.py``): for a start time other than 0 the outputs recorded at
the start time are those for t = 0.

Fixed step: time is counted in whole master steps, t_k = start_time + k * step, never
accumulated. At t_k the feedthrough instances are propagated when needed (at the start time
only, for Gauss-Seidel when its sweep leaves every output consistent, as for the project's
loops; before each record otherwise), the outputs that are only recorded are read at
recording instants, then the algorithm advances every instance to t_k+1. With
``experiment.tolerance`` the step adapts instead (``orchestrator.master.step_control``).

What crosses the FMI boundary, and where it lands in the system-wide output buffer ``y``, is
laid out by ``orchestrator.master.buffers``; docs/fmi-support.md lists the FMI types supported.

FMU-requested termination (FMI 2.0: fmi2DoStep returns fmi2Discard and
fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3.0: fmi3DoStep sets terminateSimulation)
ends the run normally, not as a failure (``fmi.slaves.Slave.requested_termination``): every
output is read once more, a last row is recorded at the FMU's last successful time (each
instance's latest outputs: under Gauss-Seidel the instances stepped before it stand at
t_k+1, the later ones at t_k), every instance is terminated, and the results have status
``RunStatus.TERMINATED`` and ``metrics["termination"]`` = {instance, time_s}. A Discard
without the terminated flag is a failure as any other.

Every FMI status is checked (``fmi_status.StatusCheck``): a warning is logged (with instance
and time), discard/error/fatal stop the run with a SimulationError naming instance, call,
simulation time, the FMU's log message and, when the FMU reports it, the violated condition;
the results recorded up to then are kept (``SimulationError.results``) and written.

No silent NaN: a NaN or infinite output stops the run naming the producer, its output and the time
(``orchestrator.master.nonfinite``).
"""
from __future__ import annotations

import logging
import time as _time
from ctypes import c_uint
from pathlib import Path
from typing import Callable

import numpy as np

from ..core import signals
from ..fmi import fmu_log as fmi_logging
from .step_control import AdaptiveStep, FixedStep, record_times
from .algorithms import ALGORITHMS, PredictorCorrector
from .coupling import Coupling
from .buffers import build_buffer
from ..core.errors import ConfigurationError, Problem, SimulationError
from ..fmi.fmu_check import BrokenFmu
from .kernel import KernelLoop
from ..fmi.call_status import StatusCheck
from .profiling import ProfiledCoupling, profile_summary
from .nonfinite import FiniteCheck, NonFiniteOutput, describe_value
from ..results.rowstream import RowStream
from ..results.recorder import Recorder, Results, add_domain_metrics
from .run_metrics import run_metrics
from .stuck import stuck_words
from ..system import Schedule, plan_schedule
from ..fmi.slaves import STATUS_NAMES, STATUS_NAMES_3, Slave, SlaveState, Termination  # noqa: F401 - re-exported
from ..core.status import RunStatus
from ..system import System

log = logging.getLogger(__name__)

__all__ = ["Master", "Schedule", "SimulationError", "Termination", "plan_schedule", "run"]


#: The choices of ``Master(loop=...)`` and ``run --loop``.
LOOPS = ("auto", "kernel", "python")


class Master:
    """Runs one System. Use as a context manager, or through ``run()``::

        with Master(system) as master:
            results = master.run()

    Parameters
    ----------
    system : System
        A validated system (``load_system``).
    progress : callable, optional
        Called with the simulation time (s) now and then, and at the end.
    schedule : Schedule, optional
        The calling order (default: ``plan_schedule(system)``).
    profile : bool, default False
        Time every FMI call of the stepping loop per instance (``metrics["profile"]``).
    read_all_outputs : bool, default False
        Read every output after every step, not only the connected ones (a check that the
        lean path changes nothing).
    on_step : callable, optional
        Called with ``(t, master)`` at every communication point, after recording.
    stream_to : str or pathlib.Path, optional
        A run folder to stream the recorded rows to as the flight goes (``rowstream``).
    loop : {"auto", "kernel", "python"}, default "auto"
        Which fixed-step loop steps the run: ``"auto"`` the compiled kernel
        (``orchestrator.master.kernel``) where it covers the run, else the Python loop; ``"kernel"``
        the kernel or a ConfigurationError saying why it cannot; ``"python"`` the Python loop.

    Attributes
    ----------
    units : dict of str to Slave
        The simulation units, by instance name, in the system's order: one per instance, the
        FMI layer's object (``fmi.slaves.Slave``) that the master instantiates, steps and frees.
    y, y_np : ctypes array, numpy.ndarray
        The system-wide output buffer (one slot per Real output, then the recorded non-Real
        ones), and a numpy view of it.
    output_index : dict
        ``{(instance, output): slot in y}``.
    recorder : Recorder
        The rows recorded so far.
    status_check : StatusCheck
        The status handling of every FMI call and log message.
    steps_done, simulated_time, stepping_wall_time : int, float, float
        Progress of the run (master steps, s simulated, s of wall time in the loop).
    controller : FixedStep or AdaptiveStep or None
        The step controller of the run (``orchestrator.master.step_control``), once it runs.
    step_log, rejected_steps : list, int
        Under step-size control: (t_start, h, error estimate) of the accepted steps, and the
        number of rejected ones (the controller's).
    termination : Termination or None
        Set when an FMU asked to end the simulation.
    loop_used, loop_reason : str or None
        After ``run``: ``"kernel"`` or ``"python"``, and why the Python loop ran (None if the
        kernel did, or if it was asked for).
    """

    def __init__(self, system: System, *, progress: Callable[[float], None] | None = None,
                 schedule: Schedule | None = None, profile: bool = False, read_all_outputs: bool = False,
                 on_step: Callable[[float, "Master"], None] | None = None,
                 stream_to: str | Path | None = None, loop: str = "auto"):
        if loop not in LOOPS:
            raise ConfigurationError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
        self.system = system
        self.loop = loop
        self.loop_used: str | None = None
        self.loop_reason: str | None = None
        self._kernel: KernelLoop | None = None
        self.experiment = system.experiment
        self.schedule = schedule or plan_schedule(system)
        self.progress = progress
        self.on_step = on_step          # called with (t, self) at every communication point, after recording
        self.profile = profile
        self.read_all_outputs = read_all_outputs
        self.k = 0                      # current master step (the communication point t_k)
        self.controller: FixedStep | AdaptiveStep | None = None
        self.steps_done = 0
        self.simulated_time = 0.0
        self.stepping_wall_time = 0.0
        self.algorithm = None
        self.profile_data: dict | None = None
        self.termination: Termination | None = None     # set when an FMU asked to end the simulation
        self._propagation: list = []
        self._recorded_readers: list = []
        self._owner: dict = {}

        # system-wide output buffer, one slot per Real output; per instance the connected outputs
        # first, then those only recorded, then the rest (orchestrator.master.buffers)
        buffer = build_buffer(system)
        self.y, self.y_np, self.units, self.output_index = buffer.y, buffer.y_np, buffer.units, buffer.index
        self._typed_records = buffer.typed_records
        self.status_check = StatusCheck(self.units, lambda: self.time)
        index = self.output_index
        columns = system.recorded
        types = {c: system.instances[n].variables[o].type for c, (n, o) in
                 ((c, tuple(c.split(".", 1))) for c in columns)}
        self.recorder = Recorder(columns, self.y_np, [index[tuple(c.split(".", 1))] for c in columns],
                                 self._n_records() + 1,    # + the row of an FMU-requested end
                                 types={c: t for c, t in types.items() if t != "Real"})
        self.stream: RowStream | None = None
        if stream_to is not None:
            self.stream = RowStream(stream_to, columns, [c for c in columns if types[c] not in ("Real", "Float32")])
            self.recorder.stream_to(self.stream)

    def _n_records(self) -> int:
        exp = self.experiment
        if getattr(exp, "tolerance", None) is not None:
            return len(record_times(exp))
        n, m = exp.n_steps, exp.steps_per_output
        return n // m + 1 + (1 if n % m else 0)

    @property
    def time(self) -> float:
        """Simulation time of the current communication point, s."""
        if self._kernel is not None:        # read while the kernel steps
            return self.experiment.start_time + self._kernel.run_state.k * self.experiment.step
        if self.controller is not None:
            return self.controller.time
        return self.experiment.start_time + self.k * self.experiment.step

    @property
    def step_log(self) -> list:
        """(t_start, h, error estimate) of the accepted steps under step-size control (else empty)."""
        return self.controller.step_log if self.controller is not None else []

    @property
    def rejected_steps(self) -> int:
        """Steps rejected by the step-size control so far."""
        return self.controller.rejected_steps if self.controller is not None else 0

    @property
    def warning_count(self) -> int:
        """FMU warnings seen so far (statuses and log messages)."""
        return self.status_check.warning_count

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
        """Extract every FMU and instantiate it.

        Raises
        ------
        SimulationError
            If an FMU cannot be loaded or instantiated (the message names it).
        ConfigurationError
            If an FMU archive is broken (``fmu_check.BrokenFmu``).
        """
        for name, unit in self.units.items():
            try:
                unit.load()
            except BrokenFmu as exc:          # a broken archive is a configuration error (exit 2)
                raise ConfigurationError(Problem(f"broken FMU archive: {exc}", unit.instance.fmu, name)) from None
            except Exception as exc:
                raise SimulationError(name, "loading the shared library", None, "failed", str(exc)) from None
            try:
                fmi_logging.add_handler(name, self.status_check.log_message)
                unit.instantiate()
            except Exception:
                raise SimulationError(name, unit.api.instantiate, None, "NULL",
                                      " | ".join(unit.errors or unit.messages)) from None
            unit.state = SlaveState.INSTANTIATED
            unit.bind()

    def initialize(self) -> None:
        """setupExperiment, initialization mode with parameters and start values, exit; read outputs.

        Raises
        ------
        SimulationError
            If an FMU refuses a call.
        """
        exp = self.experiment
        for unit in self.units.values():
            for name, function, args in unit.initialization_calls(exp.start_time, exp.stop_time):
                self.status_check.call(unit, name, function, *args)
            values = dict(unit.instance.start_values)
            values.update(unit.instance.parameters)
            self._set_values(unit, values)
        for unit in self.units.values():
            api = unit.api
            self.status_check.call(unit, api.exit_initialization, getattr(unit.fmu, api.exit_initialization),
                       unit.fmu.component)
            unit.state = SlaveState.INITIALIZED
        for unit in self.units.values():
            if unit.n_out:
                self.status_check.call(unit, unit.api.get_real, getattr(unit.fmu, unit.api.get_real), *unit.get_args)

    def _set_values(self, unit: Slave, values: dict) -> None:
        """Set parameters and start values (validated by load_system), one call per type."""
        fmu, api = unit.fmu, unit.api
        by_type: dict[str, list] = {}
        for name, value in values.items():
            var = unit.instance.variables[name]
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
            self.status_check.call(unit, setter, getattr(fmu, setter), *(args + (n,) if api.with_counts else args))

    def close(self) -> None:
        """terminate + freeInstance + remove the extracted folder of every instance (never raises)."""
        for name, unit in self.units.items():
            unit.close()
            fmi_logging.remove_handler(name, self.status_check.log_message)

    # ------------------------------------------------------------------ stepping

    def make_algorithm(self):
        """The master algorithm of the schedule, over a new ``Coupling`` of the instances.

        Returns
        -------
        GaussSeidel, Jacobi or PredictorCorrector
            The algorithm (its coupling is profiled when ``profile`` is set).
        """
        exp = self.experiment
        name = self.schedule.algorithm
        check = self.status_check
        coupling = Coupling(self.units, self.y_np, check.check, check.check_step, self.schedule, exp.start_time,
                            read_all_outputs=self.read_all_outputs)
        if self.profile:
            coupling = ProfiledCoupling(coupling)
        if name == "predictor-corrector":
            return PredictorCorrector(coupling, iterations=exp.corrector_iterations, predictor=exp.predictor)
        return ALGORITHMS[name](coupling)

    def propagate(self, k: int | None = None) -> None:
        """Propagate the feedthrough instances at the current communication point (the schedule's
        propagation order and passes; ``algorithms.Coupling.propagate``).

        Parameters
        ----------
        k : int, optional
            The master step (instances with a step multiplier propagate on their own grid only);
            None under step-size control.
        """
        self.algorithm.coupling.propagate(self._propagation, k)

    def read_recorded(self) -> None:
        """Read the outputs that are recorded but feed no input (before a record); copy the recorded
        non-Real ones (read anew) into their slots of ``y``."""
        check = self.status_check.check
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
                self.status_check.check(status, self._owner[id(port)], port.call)
            y[slots] = port.np_values[positions]

    def run(self) -> Results:
        """Step from start_time to stop_time.

        Returns
        -------
        Results
            Status ``RunStatus.COMPLETED``, or ``RunStatus.TERMINATED`` when an FMU asked to end
            the simulation.

        Raises
        ------
        SimulationError
            On an FMU failure (``master.results`` then gives what was recorded).
        """
        exp = self.experiment
        self.algorithm = algorithm = self.make_algorithm()
        coupling = algorithm.coupling
        self._recorded_readers = [(s, getattr(s.fmu.dll, s.api.get_real), s.get_recorded_args)
                                  for s in self.units.values() if s.n_recorded]
        self._owner = {id(p): s for s in self.units.values() for p in s.typed_outputs}
        self._propagation = coupling.ops(self.schedule.propagation_order) * self.schedule.propagation_passes
        self.finite = FiniteCheck(self.y_np, self.output_index, self.units, self.schedule.step_order)
        adaptive = getattr(exp, "tolerance", None) is not None
        kernel = self._choose_loop(None if adaptive else algorithm)     # compiles the kernel at first use
        self.controller = AdaptiveStep(exp, self.units, self.y_np, algorithm) if adaptive else FixedStep(exp)
        wall0 = _time.perf_counter()
        try:
            try:
                if kernel:
                    self._kernel.run(self, on_nonfinite=self.finite)     # the same check, in C
                else:
                    self._run_loop(self.controller, algorithm)
            except NonFiniteOutput:
                raise
            except SimulationError as exc:      # a NaN that reached this FMU first: name its producer
                blamed = self.finite.error(self.time, consumer=exc)
                if blamed is None:
                    raise
                raise blamed from None
        except Termination as end:
            self._end_requested(end)
        finally:
            self.stepping_wall_time = _time.perf_counter() - wall0
            if self.profile:
                self.profile_data = profile_summary(coupling, self.stepping_wall_time)
        end = self.termination
        if self.progress is not None:
            self.progress(exp.stop_time if end is None else end.time)
        for unit in self.units.values():
            fmu, api = unit.fmu, unit.api
            self.status_check.call(unit, api.terminate, getattr(fmu, api.terminate), fmu.component)
            unit.state = SlaveState.TERMINATED
        self.status_check.report_logged_errors()
        return self.results(RunStatus.COMPLETED if end is None else RunStatus.TERMINATED)

    def _choose_loop(self, algorithm) -> bool:
        """Whether the compiled kernel steps the run (``loop``); sets ``loop_used`` and ``loop_reason``."""
        if self.loop == "python":
            self.loop_used, self.loop_reason = "python", "asked for (loop = python)"
            return False
        kernel = KernelLoop()
        if algorithm is not None and kernel.prepare(self, algorithm):
            self._kernel = kernel
            self.loop_used, self.loop_reason = "kernel", None
            return True
        reason = kernel.reason if algorithm is not None else "step-size control (tolerance) runs in the Python loop"
        if self.loop == "kernel":
            raise ConfigurationError(f"loop = kernel: the stepping kernel cannot run {self.system.name}: {reason}")
        self.loop_used, self.loop_reason = "python", reason
        return False

    def _end_requested(self, end: Termination) -> None:
        """An FMU asked to end the simulation (see the module docstring): read every output, record
        the row at its last successful time, note it."""
        self.termination = end
        log.info("%s", end)
        for unit in self.units.values():
            if unit.n_out:
                status = getattr(unit.fmu.dll, unit.api.get_real)(*unit.get_args)
                if status:
                    self.status_check.check(status, unit, unit.api.get_real)
        if self._typed_records:
            self._read_typed_recorded()
        self.finite(end.time)
        recorder = self.recorder
        if recorder.n == 0 or end.time > recorder.last_time():
            recorder.record(end.time)
        self.simulated_time = end.time - self.experiment.start_time

    def _run_loop(self, controller, algorithm) -> None:
        """The stepping loop over a step controller (``orchestrator.master.step_control``: ``FixedStep``, or
        ``AdaptiveStep`` under step-size control): at every communication point propagate (at the
        first, or at each if the schedule asks), record, ``on_step``, progress; then one step."""
        record, read_recorded = self.recorder.record, self.read_recorded
        propagate, propagation = algorithm.coupling.propagate, self._propagation
        propagate_each = self.schedule.propagate_each_step
        progress, on_step = self.progress, self.on_step
        record_time, done, step = controller.record_time, controller.done, controller.step
        fixed = controller.index is not None
        first = True
        finite, finite_ok = self.finite, self.finite.ok
        while True:
            index = controller.index
            if fixed:
                self.k = index
            t = controller.time
            if first or propagate_each:
                propagate(propagation, index)
                first = False
            instant = record_time()
            if instant is not None:
                read_recorded()
                if not finite_ok():
                    finite(t)
                record(instant)
            elif not finite_ok():
                finite(t)
            if on_step is not None:
                on_step(t, self)
            if progress is not None and controller.progress_due():
                progress(t)
            if done():
                break
            step(algorithm)
            self.steps_done = controller.steps_done
            self.simulated_time = controller.simulated_time

    def results(self, status: RunStatus, error: str | None = None) -> Results:
        """The recorded results so far, with the generic run metrics (``run_metrics``).

        Parameters
        ----------
        status : RunStatus
            How the run ended (``metrics["status"]``).
        error : str, optional
            What stopped it (``metrics["error"]``).

        Returns
        -------
        Results
            Copies of the rows recorded so far, with ``metrics``.
        """
        metrics = run_metrics(self, status, error)
        results = self.recorder.results(metrics)
        if self.step_log:
            results.step_log = np.array(self.step_log)
        return results


def run(system: System, *, out_dir: str | Path | None = None,
        progress: Callable[[float], None] | None = None, profile: bool = False,
        on_step: Callable[[float, Master], None] | None = None, loop: str = "auto") -> Results:
    """Run ``system`` and return its Results; write them into ``out_dir`` if given.

    Parameters
    ----------
    system : System
        A validated system (``load_system``).
    out_dir : str or pathlib.Path, optional
        Folder for results.csv and metrics.json (created); written also when the run fails.
    progress : callable, optional
        Called with the simulation time (s) now and then, and at the end.
    profile : bool, default False
        Time every FMI call per instance (``metrics["profile"]``; slows the run a little).
    on_step : callable, optional
        Called with ``(t, master)`` at every communication point (every accepted step, t_0
        included), right after the recording (``master.recorder`` holds the rows so far); used
        by the real-time pacing and the live view (``orchestrator.views.realtime``, ``live``).
    loop : {"auto", "kernel", "python"}, default "auto"
        The fixed-step loop (``Master``); ``metrics["loop"]`` says which ran and why.

    Returns
    -------
    Results
        The recorded outputs, with the run metrics and the domain metrics
        (``recorder.add_domain_metrics``).

    Raises
    ------
    SimulationError
        On an FMU failure; its ``.results`` is what was recorded up to then, already written,
        with ``metrics["failure"]`` = instance, call, time_s, status, fmu_message and
        condition (the violated condition the FMU reported, else None).
    KeyboardInterrupt
        On Ctrl-C (or SIGTERM / SIGHUP), after writing the results so far.
    """
    wall0 = _time.perf_counter()
    master = Master(system, progress=progress, profile=profile, on_step=on_step, stream_to=out_dir, loop=loop)
    error: BaseException | None = None

    try:
        with signals.last_words(stuck_words(master, system, out_dir, wall0)), master:
            results = master.run()
    except SimulationError as exc:
        error = exc
        results = master.results(RunStatus.FAILED, str(exc))
        # the same facts as the exception, structured, for sweeps and reports read from metrics.json
        results.metrics["failure"] = {"instance": exc.instance, "call": exc.call, "time_s": exc.time,
                                      "status": exc.status, "fmu_message": exc.fmu_message,
                                      "condition": exc.condition}
        if isinstance(exc, NonFiniteOutput):
            results.metrics["failure"].update(variable=exc.variable, value=describe_value(exc.value),
                                              consumer=None if exc.consumer is None else str(exc.consumer))
    except KeyboardInterrupt as exc:     # Ctrl-C, or SIGTERM / SIGHUP as signals.Interrupted
        error = exc
        name = getattr(exc, "signal_name", "SIGINT")
        results = master.results(RunStatus.INTERRUPTED, f"interrupted by {name}")
        results.metrics["signal"] = name
    except BaseException as exc:    # a bug: the streamed rows stay, the file is closed; but rows that
        if master.stream is not None:   # could not be streamed (OSError: a full disk) leave no partial file
            master.stream.close(remove=isinstance(exc, OSError))
        raise
    results.metrics["wall_time_s"] = _time.perf_counter() - wall0
    add_domain_metrics(results, system)
    if out_dir is not None:
        try:
            results.write(out_dir)
            step_log = getattr(results, "step_log", None)
            if step_log is not None:
                np.savetxt(Path(out_dir) / "steps.csv", step_log, delimiter=",", fmt="%.17g",
                           header="t_start,step,error_estimate", comments="")
        finally:
            master.stream.close()   # the complete file is there, or the write failed (disk full): no stray copy
    if isinstance(error, SimulationError):
        error.results = results
        raise error
    if error is not None:
        raise error
    return results
