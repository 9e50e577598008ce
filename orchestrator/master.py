"""Fixed-step co-simulation master on fmpy's FMU2Slave and FMU3Slave (FMI 2.0 and 3.0 Co-Simulation).

Life cycle of every instance: extract, instantiate, setupExperiment, enterInitializationMode,
set parameters and input start values, exitInitializationMode, read outputs; then the
stepping loop; then terminate, freeInstance and removal of the extracted folder, on every
exit path (normal end, FMU error, Python exception, Ctrl-C).

FMI 2.0 and FMI 3.0 instances can be mixed; each instance's version comes from its
modelDescription (``fmiVersion``) and fixes, at load time, which C functions and argument
packs it is driven with (``_Api``, ``_Slave.bind``): fmi2GetReal/fmi2SetReal/fmi2DoStep, or
fmi3GetFloat64/fmi3SetFloat64 (with their extra ``nValues``)/fmi3DoStep (with its output
flags), so the stepping loop is the same for both. FMI 3.0 differences handled here: the
start and stop time go to fmi3EnterInitializationMode (there is no setupExperiment);
instances are created with eventModeUsed and earlyReturnAllowed false, so doStep's
eventHandlingNeeded and earlyReturn stay unused; its terminateSimulation = true stops the
run like an error status (a SimulationError, the instance then terminated and freed);
Integer parameters are Int32 and Enumerations Int64; log messages are plain strings routed
by the instanceEnvironment (``fmi_logging``). pythonfmu3 ignores the start time given to
fmi3EnterInitializationMode and takes it from the first fmi3DoStep (``fmus/fmu_support3.py``):
for a start time other than 0 the outputs recorded at the start time are those for t = 0.

Time is counted in whole master steps: t_k = start_time + k * step, never accumulated.

Calling order (``plan_schedule``), from the outputs' declared dependencies on inputs
(ModelStructure): an instance is *feedthrough* if any of its outputs depends directly on
an input, and an output is *consistent at t* when it has the value the coupled system
has at t.

Propagation at a communication point t_k: the feedthrough instances, in dependency
order, each get their inputs set from the current outputs and then have their outputs
read, so after it every output is consistent at t_k (the system has no algebraic loop;
an instance-level cycle without a variable-level one takes more than one pass, and the
number of passes is computed beforehand). Recorded values are taken after it, so a gain's
output at t always reflects its input at t.

Jacobi, one master step t_k -> t_k+1:
    propagate at t_k; record t_k; set the inputs of the other instances from the outputs
    at t_k; doStep every instance over [t_k, t_k+1] (all inputs held at their t_k values);
    read the outputs of every instance that has an output independent of its inputs.

Gauss-Seidel (default), one master step:
    record t_k; then the instances one after another in the stepping order, each: set its
    inputs from the latest outputs, doStep, read its outputs; so an instance stepped later
    receives the outputs at t_k+1 of the instances stepped before it.
    Stepping order: the strongly connected components of the connection graph in
    dependency order (a component feeding another one goes first); inside a component
    (a feedback loop), first the instances without feedthrough, then the feedthrough ones
    in dependency order, ties by declaration order. That cuts every feedback loop at the
    input of a block without feedthrough, the only place where a one-step delay is
    unavoidable: for Controller -> Quadrotor -> Controller the plant integrates with the
    forces at t_k, and the controller then steps with the plant state at t_k+1, which
    leaves its forces consistent at t_k+1. When every output is consistent after the sweep
    (as there), the propagation is done once at the start time only; otherwise before each
    record as well. The plant thus integrates exactly the forces that are recorded.
    Cutting the loop at the controller's output instead (feedthrough blocks first) is also
    first order, and which cut has the smaller error constant depends on the blocks (on the
    ideal loop the other cut is smaller, with an actuator lag in the loop this one is), so
    the order follows the consistency argument.

Both algorithms are first order in the step for smooth systems. Every FMI status is checked: a
warning is logged (with instance and time), discard/error/fatal stop the run with a
SimulationError naming instance, call, simulation time and the FMU's log message; the
results recorded up to then are kept (``SimulationError.results``) and written.
"""
from __future__ import annotations

import ctypes
import logging
import os
import shutil
import time as _time
from collections import deque
from ctypes import byref, c_bool, c_char_p, c_double, c_int, c_int32, c_int64, c_uint
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback

from . import fmi_logging
from .recorder import Recorder, Results, add_domain_metrics
from .system import System, strongly_connected_components

log = logging.getLogger(__name__)

STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
STATUS_NAMES_3 = tuple(name.replace("fmi2", "fmi3") for name in STATUS_NAMES)
_MAX_WARNINGS_LOGGED = 5     # per instance and source; the rest are counted


class SimulationError(Exception):
    """An FMU failed during a run.

    Attributes: instance, call (FMI function), time (s, the communication point), status
    (FMI status name), fmu_message (what the FMU logged), results (recorded so far).
    """

    def __init__(self, instance: str, call: str, time: float | None, status: str,
                 fmu_message: str = "", results: Results | None = None):
        self.instance, self.call, self.time, self.status = instance, call, time, status
        self.fmu_message = fmu_message
        self.results = results
        when = f" at t = {time:.6g} s" if time is not None else ""
        said = f": {fmu_message}" if fmu_message else " (the FMU logged no message)"
        super().__init__(f"{instance}: {call} returned {status}{when}{said}")


# --------------------------------------------------------------------------- schedule

@dataclass
class Schedule:
    """Calling order of a system (see the module docstring)."""

    algorithm: str
    step_order: list[str]            # instances in stepping order
    propagation_order: list[str]     # feedthrough instances in dependency order
    propagation_passes: int          # passes of propagation_order to make every output consistent
    propagate_each_step: bool        # False: (Gauss-Seidel) the sweep already leaves all outputs consistent
    read_after_step: list[str]       # Jacobi: instances whose outputs are read right after doStep


def _ordered(nodes: list[str], edges: dict[str, set[str]], rank: dict[str, int]) -> list[str]:
    """Topological order of ``nodes`` (edges restricted to them), ties and cycles broken by rank."""
    members = set(nodes)
    indegree = {n: 0 for n in nodes}
    for n in nodes:
        for m in edges.get(n, ()):
            if m in members and m != n:
                indegree[m] += 1
    order, remaining = [], set(nodes)
    while remaining:
        ready = [n for n in remaining if indegree[n] == 0]
        node = min(ready or remaining, key=rank.__getitem__)   # no ready node: a cycle, cut it here
        order.append(node)
        remaining.discard(node)
        for m in edges.get(node, ()):
            if m in remaining and m != node:
                indegree[m] -= 1
    return order


def plan_schedule(system: System, algorithm: str | None = None) -> Schedule:
    """Stepping and propagation order of ``system`` for ``algorithm`` (default: the experiment's)."""
    algorithm = algorithm or system.experiment.algorithm
    instances = system.instances
    rank = {name: n for n, name in enumerate(instances)}
    edges: dict[str, set[str]] = {name: set() for name in instances}
    for c in system.connections:
        if c.source != c.target:
            edges[c.source].add(c.target)
    source = {(c.target, c.target_variable): (c.source, c.source_variable) for c in system.connections}
    feedthrough = [n for n in instances if instances[n].feedthrough]

    def outputs_valid_after(inst, valid) -> set:
        """Outputs of ``inst`` consistent after setting its inputs from ``valid`` sources."""
        result = set()
        for out in instances[inst].real_outputs:
            deps = instances[inst].dependencies[out]
            if all(source.get((inst, i)) in valid or (inst, i) not in source for i in deps):
                result.add((inst, out))
        return result

    all_outputs = {(n, o) for n in instances for o in instances[n].real_outputs}

    # propagation: repeat the pass until every output is consistent
    propagation_order = _ordered(feedthrough, edges, rank)
    valid = {(n, o) for n in instances for o in instances[n].real_outputs if not instances[n].dependencies[o]}
    passes = 0
    while valid != all_outputs and propagation_order:
        before = len(valid)
        for inst in propagation_order:
            valid |= outputs_valid_after(inst, valid)
        passes += 1
        if len(valid) == before:       # cannot happen without an algebraic loop (validated)
            raise RuntimeError("propagation does not converge: algebraic loop")
    if propagation_order and passes == 0:
        passes = 1

    if algorithm == "jacobi":
        step_order = list(instances)
        propagate_each_step = True
    else:
        components = strongly_connected_components(list(instances), edges)
        comp_of = {n: k for k, comp in enumerate(components) for n in comp}
        comp_edges: dict[int, set[int]] = {k: set() for k in range(len(components))}
        for a, targets in edges.items():
            for b in targets:
                if comp_of[a] != comp_of[b]:
                    comp_edges[comp_of[a]].add(comp_of[b])
        comp_rank = {k: min(rank[n] for n in comp) for k, comp in enumerate(components)}
        step_order = []
        for k in _ordered(list(range(len(components))), comp_edges, comp_rank):
            comp = sorted(components[k], key=rank.__getitem__)
            step_order += _ordered([n for n in comp if not instances[n].feedthrough], edges, rank)
            step_order += _ordered([n for n in comp if instances[n].feedthrough], edges, rank)
        swept: set = set()
        for inst in step_order:
            swept |= outputs_valid_after(inst, swept)
        propagate_each_step = swept != all_outputs
    read_after_step = [n for n in instances
                       if any(not instances[n].dependencies[o] for o in instances[n].real_outputs)
                       or not instances[n].feedthrough]
    return Schedule(algorithm, step_order, propagation_order, passes, propagate_each_step, read_after_step)


# --------------------------------------------------------------------------- slaves

@dataclass(frozen=True)
class _Api:
    """The FMI functions one instance is driven with, by FMI version (chosen at load time)."""

    fmi: int
    slave_class: type
    instantiate: str
    enter_initialization: str
    exit_initialization: str
    get_real: str                    # reads Real (FMI 2.0) / Float64 (FMI 3.0) values
    set_real: str
    do_step: str
    terminate: str
    free_instance: str
    setters: dict                    # Variable.type -> (setter, ctypes element type)
    with_counts: bool                # FMI 3.0: getters and setters take nValues after the values
    status_names: tuple

    def status_name(self, status: int) -> str:
        return self.status_names[status] if 0 <= status < len(self.status_names) else f"status {status}"


_FMI2 = _Api(2, FMU2Slave, "fmi2Instantiate", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
             "fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2Terminate", "fmi2FreeInstance",
             {"Real": ("fmi2SetReal", c_double), "Integer": ("fmi2SetInteger", c_int),
              "Enumeration": ("fmi2SetInteger", c_int), "Boolean": ("fmi2SetBoolean", c_int),
              "String": ("fmi2SetString", c_char_p)},
             False, STATUS_NAMES)
_FMI3 = _Api(3, FMU3Slave, "fmi3InstantiateCoSimulation", "fmi3EnterInitializationMode",
             "fmi3ExitInitializationMode", "fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep", "fmi3Terminate",
             "fmi3FreeInstance",
             {"Real": ("fmi3SetFloat64", c_double), "Integer": ("fmi3SetInt32", c_int32),
              "Enumeration": ("fmi3SetInt64", c_int64), "Boolean": ("fmi3SetBoolean", c_bool),
              "String": ("fmi3SetString", c_char_p)},
             True, STATUS_NAMES_3)
_NO_INTERMEDIATE_UPDATE = fmi3IntermediateUpdateCallback()   # NULL: not used (earlyReturnAllowed false)


def _api_of(model_description) -> _Api:
    version = getattr(model_description, "fmiVersion", None) or "2.0"
    return _FMI3 if version.startswith("3.") else _FMI2


class _Slave:
    """One FMU instance at run time: fmpy object, value references, preallocated buffers."""

    def __init__(self, name: str, instance, y_buffer, offset: int):
        self.name = name
        self.instance = instance
        self.api = _api_of(instance.model_description)
        self.unzipdir: str | None = None
        self.fmu: FMU2Slave | FMU3Slave | None = None
        self.environment: int | None = None            # FMI 3.0 instanceEnvironment token (fmi_logging)
        self.state = "new"   # new -> instantiated -> initialized -> terminated | discarded | error | fatal
        outputs = instance.real_outputs
        self.output_names = outputs
        self.offset = offset
        self.n_out = len(outputs)
        self.out_vr = (c_uint * max(1, self.n_out))(*[instance.variables[o].value_reference for o in outputs])
        # a view into the system-wide output buffer: getReal writes straight into it
        if self.n_out:
            self.out_values = (c_double * self.n_out).from_buffer(y_buffer, offset * ctypes.sizeof(c_double))
        else:
            self.out_values = (c_double * 1)()
        self.n_in = 0
        self.in_vr = (c_uint * 1)()
        self.in_values = (c_double * 1)()
        self.in_np = np.zeros(1)
        self.in_src = np.zeros(0, dtype=np.intp)
        # fmi3DoStep's output flags; terminate_requested is never set for FMI 2.0 (one loop for both)
        self.event_needed, self.terminate_requested, self.early_return = c_bool(), c_bool(), c_bool()
        self.last_successful_time = c_double()
        self.messages: deque[str] = deque(maxlen=5)    # recent warning messages of the FMU
        self.errors: list[str] = []                    # error messages not yet reported
        self.logged = 0
        self.set_args: tuple = ()
        self.get_args: tuple = ()
        self.step_tail: tuple = ()

    def connect_inputs(self, inputs: list[str], sources: list[int]) -> None:
        self.n_in = len(inputs)
        self.in_vr = (c_uint * max(1, self.n_in))(*[self.instance.variables[i].value_reference for i in inputs])
        self.in_values = (c_double * max(1, self.n_in))()
        self.in_np = np.frombuffer(self.in_values, dtype=np.float64)
        self.in_src = np.array(sources, dtype=np.intp)

    def load(self) -> None:
        """Extract the FMU and load its shared library (raises what fmpy raises)."""
        md = self.instance.model_description
        self.unzipdir = fmpy.extract(str(self.instance.fmu))
        self.fmu = self.api.slave_class(guid=md.guid, unzipDirectory=self.unzipdir,
                                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)

    def instantiate(self) -> None:
        """Instantiate with logging on, through the process-wide callbacks of ``fmi_logging``;
        raises if the FMU returns NULL. Logging is on for every category: restricting it to the
        logStatus* categories drops pythonfmu's fatal messages (which come without a category)."""
        fmu = self.fmu
        if self.api.fmi == 2:
            fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
            return
        # not FMU3Slave.instantiate: it passes no instanceEnvironment and a callback owned by fmu
        self.environment = fmi_logging.environment(self.name)
        fmu.logMessage, fmu.intermediateUpdate = fmi_logging.LOG_MESSAGE_3, _NO_INTERMEDIATE_UPDATE
        resources = os.path.join(self.unzipdir, "resources") + os.path.sep     # as fmpy passes it
        fmu.component = fmu.fmi3InstantiateCoSimulation(
            self.name.encode(), self.instance.model_description.guid.encode(), resources.encode(),
            False, True, False, False, (c_uint * 0)(), 0,      # visible, loggingOn, eventModeUsed, earlyReturnAllowed
            self.environment, fmi_logging.LOG_MESSAGE_3, _NO_INTERMEDIATE_UPDATE)
        if not fmu.component:
            fmu.component = None
            raise RuntimeError("fmi3InstantiateCoSimulation returned NULL")

    def bind(self) -> None:
        """The argument packs of the stepping calls, fixed once the instance exists:
        ``set_real(*set_args)``, ``get_real(*get_args)``, ``do_step(component, t, h, *step_tail)``."""
        c = self.fmu.component
        if self.api.with_counts:
            self.set_args = (c, self.in_vr, self.n_in, self.in_values, self.n_in)
            self.get_args = (c, self.out_vr, self.n_out, self.out_values, self.n_out)
            self.step_tail = (True, byref(self.event_needed), byref(self.terminate_requested),
                              byref(self.early_return), byref(self.last_successful_time))
        else:
            self.set_args = (c, self.in_vr, self.n_in, self.in_values)
            self.get_args = (c, self.out_vr, self.n_out, self.out_values)
            self.step_tail = (1,)      # noSetFMUStatePriorToCurrentPoint

    def _release_pythonfmu_state(self, fmu) -> None:
        """Work around a use-after-free at process exit in pythonfmu 0.7's (and pythonfmu3 0.3's) binaries.

        Their shared library is never unloaded by dlclose, so at exit its static
        ``shared_ptr<PyState>`` is destroyed first and the library destructor then assigns
        to it (``finalizePythonInterpreter``), which corrupts the heap and aborts the process
        now and then ("corrupted double-linked list"). Calling that exported function once
        the instance is freed releases the state while it is still valid; the destructor then
        finds it empty. Only for FMUs generated by PythonFMU or pythonfmu3 (generationTool
        "PythonFMU 0.7.0", or "quadrotor-fmi ... (pythonfmu 0.7.0)" / "(pythonfmu3 0.3.4)" as
        build_fmus writes it), and only if the symbol exists.
        """
        tool = getattr(self.instance.model_description, "generationTool", None) or ""
        if "pythonfmu" not in tool.lower():
            return
        finalize = getattr(fmu.dll, "finalizePythonInterpreter", None)
        if finalize is not None:
            finalize.restype = None
            finalize.argtypes = []
            finalize()

    def close(self) -> None:
        """End the instance as the FMI state machine allows, remove the extracted folder; never raises.

        Step mode or after Discard: terminate, then freeInstance. After Error: freeInstance
        only. After Fatal no function of the instance may be called at all, so the instance is
        left as it is (for pythonfmu and pythonfmu3, freeing it then would release its Python
        objects a second time and corrupt the interpreter). The same for FMI 2.0 and 3.0.
        """
        fmu, api = self.fmu, self.api
        try:
            if fmu is None:
                pass
            elif self.state == "fatal":
                self._release_pythonfmu_state(fmu)
            else:
                if fmu.component is not None:
                    if self.state in ("initialized", "discarded"):
                        try:
                            status = getattr(fmu, api.terminate)(fmu.component)
                            if status == 1:
                                log.warning("%s: %s returned %s", self.name, api.terminate, api.status_name(1))
                        except FMICallException as exc:
                            log.warning("%s: %s failed: %s", self.name, api.terminate, exc)
                        self.state = "terminated"
                    getattr(fmu, api.free_instance)(fmu.component)
                    fmu.component = None
                self._release_pythonfmu_state(fmu)
                fmu.freeLibrary()
        except Exception as exc:       # cleanup must go on for the other instances
            log.warning("%s: freeing the instance failed: %s", self.name, exc)
        finally:
            self.fmu = None
            fmi_logging.release_environment(self.environment)
            self.environment = None
            if self.unzipdir is not None:
                shutil.rmtree(self.unzipdir, ignore_errors=True)
                self.unzipdir = None


# --------------------------------------------------------------------------- master

class Master:
    """Runs one System. Use as a context manager, or through ``run()``::

        with Master(system) as master:
            results = master.run()
    """

    def __init__(self, system: System, *, progress: Callable[[float], None] | None = None,
                 schedule: Schedule | None = None):
        self.system = system
        self.experiment = system.experiment
        self.schedule = schedule or plan_schedule(system)
        self.progress = progress
        self.k = 0                      # current master step (the communication point t_k)
        self.steps_done = 0
        self.warning_count = 0
        self.stepping_wall_time = 0.0

        # system-wide output buffer, one slot per Real output
        names = list(system.instances)
        n_total = sum(len(system.instances[n].real_outputs) for n in names)
        self.y = (c_double * max(1, n_total))()
        self.y_np = np.frombuffer(self.y, dtype=np.float64)
        self.slaves: dict[str, _Slave] = {}
        index: dict[tuple[str, str], int] = {}
        offset = 0
        for n in names:
            slave = _Slave(n, system.instances[n], self.y, offset)
            for j, o in enumerate(slave.output_names):
                index[(n, o)] = offset + j
            offset += slave.n_out
            self.slaves[n] = slave
        self.output_index = index
        for n, slave in self.slaves.items():
            conns = [c for c in system.connections if c.target == n]
            slave.connect_inputs([c.target_variable for c in conns],
                                 [index[(c.source, c.source_variable)] for c in conns])

        columns = system.recorded
        self.recorder = Recorder(columns, self.y_np, [index[tuple(c.split(".", 1))] for c in columns],
                                 self._n_records())

    def _n_records(self) -> int:
        n, m = self.experiment.n_steps, self.experiment.steps_per_output
        return n // m + 1 + (1 if n % m else 0)

    @property
    def time(self) -> float:
        """Simulation time of the current communication point, s."""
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

    def _check(self, status: int, slave: _Slave, call: str) -> None:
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

    def _check_step(self, status: int, slave: _Slave) -> None:
        """A doStep that returned non-OK, or (FMI 3.0) asked to end the simulation."""
        if slave.terminate_requested.value:
            label = f"{slave.api.status_name(status)} with terminateSimulation = true"
            if status >= 2:
                slave.state = {2: "discarded", 4: "fatal"}.get(status, "error")
            said = " | ".join(slave.errors or slave.messages) or "the FMU asked to end the simulation"
            slave.errors.clear()
            raise SimulationError(slave.name, slave.api.do_step, self.time, label, said)
        self._check(status, slave, slave.api.do_step)

    def _call(self, slave: _Slave, call: str, function, *args):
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

    def _set_values(self, slave: _Slave, values: dict) -> None:
        """Set parameters and start values (validated by load_system), one call per type."""
        fmu, api = slave.fmu, slave.api
        by_type: dict[str, list] = {}
        for name, value in values.items():
            var = slave.instance.variables[name]
            by_type.setdefault(var.type, []).append((var.value_reference, value))
        for kind, pairs in by_type.items():
            n = len(pairs)
            setter, ctype = api.setters[kind]
            if kind == "Real":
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

    def _ops(self, names):
        """Per instance, resolved once: (slave, setReal, its arguments, getReal, its arguments,
        doStep, component, doStep's arguments after (component, t, h), n_in, input buffer,
        input sources, n_out, terminateSimulation flag); the functions are the dll's own
        (FMI 2.0 fmi2SetReal/fmi2GetReal/fmi2DoStep or FMI 3.0 fmi3SetFloat64/fmi3GetFloat64/
        fmi3DoStep), on which fmpy has set argtypes and restype."""
        ops = []
        for n in names:
            s = self.slaves[n]
            dll, api = s.fmu.dll, s.api
            ops.append((s, getattr(dll, api.set_real), s.set_args, getattr(dll, api.get_real), s.get_args,
                        getattr(dll, api.do_step), s.fmu.component, s.step_tail,
                        s.n_in, s.in_np, s.in_src, s.n_out, s.terminate_requested))
        return ops

    def run(self) -> Results:
        """Step from start_time to stop_time; return the Results (raise SimulationError on FMU failure,
        with the results so far attached)."""
        exp = self.experiment
        sched = self.schedule
        t0, h, n_steps, every = exp.start_time, exp.step, exp.n_steps, exp.steps_per_output
        y, take, check, check_step = self.y_np, np.take, self._check, self._check_step
        record = self.recorder.record
        propagation = self._ops(sched.propagation_order) * sched.propagation_passes
        step_ops = self._ops(sched.step_order)
        jacobi = sched.algorithm == "jacobi"
        if jacobi:
            # feedthrough instances get their inputs in the propagation
            set_before = [op for op in step_ops if op[0].name not in sched.propagation_order and op[8]]
            read_after = [op for op in step_ops if op[0].name in sched.read_after_step]
        propagate_each = sched.propagate_each_step
        progress = self.progress
        progress_every = max(1, n_steps // 500)
        k = 0
        wall0 = _time.perf_counter()
        try:
            while True:
                self.k = k
                t = t0 + k * h
                if k == 0 or propagate_each:
                    for s, set_real, set_args, get_real, get_args, _, _, _, n_in, in_np, in_src, n_out, _ in propagation:
                        if n_in:
                            take(y, in_src, out=in_np, mode="clip")
                            status = set_real(*set_args)
                            if status:
                                check(status, s, s.api.set_real)
                        if n_out:
                            status = get_real(*get_args)
                            if status:
                                check(status, s, s.api.get_real)
                if k % every == 0 or k == n_steps:
                    record(t)
                if progress is not None and k % progress_every == 0:
                    progress(t)
                if k == n_steps:
                    break
                if jacobi:
                    for s, set_real, set_args, _, _, _, _, _, _, in_np, in_src, _, _ in set_before:
                        take(y, in_src, out=in_np, mode="clip")
                        status = set_real(*set_args)
                        if status:
                            check(status, s, s.api.set_real)
                    for s, _, _, _, _, do_step, c, tail, _, _, _, _, stop in step_ops:
                        status = do_step(c, t, h, *tail)
                        if status or stop.value:
                            check_step(status, s)
                    for s, _, _, get_real, get_args, _, _, _, _, _, _, n_out, _ in read_after:
                        if n_out:
                            status = get_real(*get_args)
                            if status:
                                check(status, s, s.api.get_real)
                else:
                    for s, set_real, set_args, get_real, get_args, do_step, c, tail, n_in, in_np, in_src, n_out, stop \
                            in step_ops:
                        if n_in:
                            take(y, in_src, out=in_np, mode="clip")
                            status = set_real(*set_args)
                            if status:
                                check(status, s, s.api.set_real)
                        status = do_step(c, t, h, *tail)
                        if status or stop.value:
                            check_step(status, s)
                        if n_out:
                            status = get_real(*get_args)
                            if status:
                                check(status, s, s.api.get_real)
                k += 1
                self.steps_done = k
        finally:
            self.stepping_wall_time = _time.perf_counter() - wall0
        if progress is not None:
            progress(t0 + n_steps * h)
        for slave in self.slaves.values():
            fmu, api = slave.fmu, slave.api
            self._call(slave, api.terminate, getattr(fmu, api.terminate), fmu.component)
            slave.state = "terminated"
        self._report_logged_errors()
        return self.results("completed")

    def results(self, status: str, error: str | None = None) -> Results:
        """The recorded results so far, with the generic run metrics."""
        exp = self.experiment
        simulated = self.steps_done * exp.step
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
        return self.recorder.results(metrics)


def run(system: System, *, out_dir: str | Path | None = None,
        progress: Callable[[float], None] | None = None) -> Results:
    """Run ``system`` and return its Results; write them into ``out_dir`` if given.

    system      a validated System (``load_system``)
    out_dir     folder for results.csv and metrics.json (created); written also when the run fails
    progress    called with the simulation time (s) now and then, and at the end

    On an FMU failure raises SimulationError (``.results``: what was recorded up to then,
    already written, with ``metrics["failure"]`` = instance, call, time_s, status and
    fmu_message of the error); on Ctrl-C writes the results so far and re-raises KeyboardInterrupt.
    """
    wall0 = _time.perf_counter()
    master = Master(system, progress=progress)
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
    except KeyboardInterrupt as exc:
        error = exc
        results = master.results("interrupted", "interrupted by the user")
    results.metrics["wall_time_s"] = _time.perf_counter() - wall0
    add_domain_metrics(results, system)
    if out_dir is not None:
        results.write(out_dir)
    if isinstance(error, SimulationError):
        error.results = results
        raise error
    if error is not None:
        raise error
    return results
