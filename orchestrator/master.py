"""Fixed-step co-simulation master on fmpy's FMU2Slave (FMI 2.0 Co-Simulation).

Life cycle of every instance: extract, instantiate, setupExperiment, enterInitializationMode,
set parameters and input start values, exitInitializationMode, read outputs; then the
stepping loop; then terminate, freeInstance and removal of the extracted folder, on every
exit path (normal end, FMU error, Python exception, Ctrl-C).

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
import shutil
import time as _time
from collections import deque
from ctypes import c_char_p, c_double, c_int, c_uint
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import fmpy
import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from . import fmi_logging
from .recorder import Recorder, Results, add_domain_metrics
from .system import System, strongly_connected_components

log = logging.getLogger(__name__)

STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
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

class _Slave:
    """One FMU instance at run time: fmpy object, value references, preallocated buffers."""

    def __init__(self, name: str, instance, y_buffer, offset: int):
        self.name = name
        self.instance = instance
        self.unzipdir: str | None = None
        self.fmu: FMU2Slave | None = None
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
        self.messages: deque[str] = deque(maxlen=5)    # recent warning messages of the FMU
        self.errors: list[str] = []                    # error messages not yet reported
        self.logged = 0

    def connect_inputs(self, inputs: list[str], sources: list[int]) -> None:
        self.n_in = len(inputs)
        self.in_vr = (c_uint * max(1, self.n_in))(*[self.instance.variables[i].value_reference for i in inputs])
        self.in_values = (c_double * max(1, self.n_in))()
        self.in_np = np.frombuffer(self.in_values, dtype=np.float64)
        self.in_src = np.array(sources, dtype=np.intp)

    def _release_pythonfmu_state(self, fmu: FMU2Slave) -> None:
        """Work around a use-after-free at process exit in pythonfmu 0.7's binaries.

        Their shared library is never unloaded by dlclose, so at exit its static
        ``shared_ptr<PyState>`` is destroyed first and the library destructor then assigns
        to it (``finalizePythonInterpreter``), which corrupts the heap and aborts the process
        now and then ("corrupted double-linked list"). Calling that exported function once
        the instance is freed releases the state while it is still valid; the destructor then
        finds it empty. Only for FMUs generated by PythonFMU, and only if the symbol exists.
        """
        tool = getattr(self.instance.model_description, "generationTool", None) or ""
        if not tool.startswith("PythonFMU"):
            return
        finalize = getattr(fmu.dll, "finalizePythonInterpreter", None)
        if finalize is not None:
            finalize.restype = None
            finalize.argtypes = []
            finalize()

    def close(self) -> None:
        """End the instance as the FMI 2.0 state machine allows, remove the extracted folder; never raises.

        Step mode or after fmi2Discard: fmi2Terminate, then fmi2FreeInstance. After fmi2Error:
        fmi2FreeInstance only. After fmi2Fatal no function of the instance may be called at
        all, so the instance is left as it is (for pythonfmu, freeing it then would release
        its Python objects a second time and corrupt the interpreter).
        """
        fmu = self.fmu
        try:
            if fmu is None:
                pass
            elif self.state == "fatal":
                self._release_pythonfmu_state(fmu)
            else:
                if fmu.component is not None:
                    if self.state in ("initialized", "discarded"):
                        try:
                            status = fmu.fmi2Terminate(fmu.component)
                            if status == 1:
                                log.warning("%s: fmi2Terminate returned fmi2Warning", self.name)
                        except FMICallException as exc:
                            log.warning("%s: fmi2Terminate failed: %s", self.name, exc)
                        self.state = "terminated"
                    fmu.fmi2FreeInstance(fmu.component)
                    fmu.component = None
                self._release_pythonfmu_state(fmu)
                fmu.freeLibrary()
        except Exception as exc:       # cleanup must go on for the other instances
            log.warning("%s: freeing the instance failed: %s", self.name, exc)
        finally:
            self.fmu = None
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
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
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
        if status == 1:
            self.warning_count += 1
            slave.logged += 1
            if slave.logged <= _MAX_WARNINGS_LOGGED:
                log.warning("%s: %s returned fmi2Warning at t = %.6g s", slave.name, call, self.time)
            return
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else f"status {status}"
        slave.state = {2: "discarded", 4: "fatal"}.get(status, "error")
        said = " | ".join(slave.errors or slave.messages)
        slave.errors.clear()
        raise SimulationError(slave.name, call, self.time, label, said)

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
            inst = slave.instance
            md = inst.model_description
            slave.unzipdir = fmpy.extract(str(inst.fmu))
            try:
                slave.fmu = FMU2Slave(guid=md.guid, unzipDirectory=slave.unzipdir,
                                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            except Exception as exc:
                raise SimulationError(name, "loading the shared library", None, "failed", str(exc)) from None
            try:
                # logging on for every category: restricting it to the logStatus* categories
                # drops pythonfmu's fatal messages (which come without a category)
                fmi_logging.add_handler(name, self._fmu_log)
                slave.fmu.instantiate(callbacks=fmi_logging.callbacks(), loggingOn=True)
            except Exception:
                raise SimulationError(name, "fmi2Instantiate", None, "NULL",
                                      " | ".join(slave.errors or slave.messages)) from None
            slave.state = "instantiated"

    def initialize(self) -> None:
        """setupExperiment, initialization mode with parameters and start values, exit; read outputs."""
        exp = self.experiment
        for slave in self.slaves.values():
            fmu = slave.fmu
            self._call(slave, "fmi2SetupExperiment", fmu.fmi2SetupExperiment,
                       fmu.component, 0, 0.0, exp.start_time, 1, exp.stop_time)
            self._call(slave, "fmi2EnterInitializationMode", fmu.fmi2EnterInitializationMode, fmu.component)
            values = dict(slave.instance.start_values)
            values.update(slave.instance.parameters)
            self._set_values(slave, values)
        for slave in self.slaves.values():
            fmu = slave.fmu
            self._call(slave, "fmi2ExitInitializationMode", fmu.fmi2ExitInitializationMode, fmu.component)
            slave.state = "initialized"
        for slave in self.slaves.values():
            if slave.n_out:
                fmu = slave.fmu
                self._call(slave, "fmi2GetReal", fmu.fmi2GetReal, fmu.component, slave.out_vr,
                           slave.n_out, slave.out_values)

    def _set_values(self, slave: _Slave, values: dict) -> None:
        fmu = slave.fmu
        by_type: dict[str, list] = {}
        for name, value in values.items():
            var = slave.instance.variables[name]
            by_type.setdefault(var.type, []).append((var.value_reference, value))
        for kind, pairs in by_type.items():
            vr = (c_uint * len(pairs))(*[p[0] for p in pairs])
            if kind == "Real":
                self._call(slave, "fmi2SetReal", fmu.fmi2SetReal, fmu.component, vr, len(pairs),
                           (c_double * len(pairs))(*[p[1] for p in pairs]))
            elif kind in ("Integer", "Enumeration"):
                self._call(slave, "fmi2SetInteger", fmu.fmi2SetInteger, fmu.component, vr, len(pairs),
                           (c_int * len(pairs))(*[p[1] for p in pairs]))
            elif kind == "Boolean":
                self._call(slave, "fmi2SetBoolean", fmu.fmi2SetBoolean, fmu.component, vr, len(pairs),
                           (c_int * len(pairs))(*[1 if p[1] else 0 for p in pairs]))
            else:
                self._call(slave, "fmi2SetString", fmu.fmi2SetString, fmu.component, vr, len(pairs),
                           (c_char_p * len(pairs))(*[str(p[1]).encode() for p in pairs]))

    def close(self) -> None:
        """terminate + freeInstance + remove the extracted folder of every instance."""
        for name, slave in self.slaves.items():
            slave.close()
            fmi_logging.remove_handler(name, self._fmu_log)

    # ------------------------------------------------------------------ stepping

    def _ops(self, names):
        """(setReal, getReal, doStep, component, buffers...) per instance, resolved once."""
        ops = []
        for n in names:
            s = self.slaves[n]
            dll = s.fmu.dll     # fmpy has set argtypes/restype on these function pointers
            ops.append((s, dll.fmi2SetReal, dll.fmi2GetReal, dll.fmi2DoStep, s.fmu.component,
                        s.n_in, s.in_vr, s.in_values, s.in_np, s.in_src,
                        s.n_out, s.out_vr, s.out_values))
        return ops

    def run(self) -> Results:
        """Step from start_time to stop_time; return the Results (raise SimulationError on FMU failure,
        with the results so far attached)."""
        exp = self.experiment
        sched = self.schedule
        t0, h, n_steps, every = exp.start_time, exp.step, exp.n_steps, exp.steps_per_output
        y, take, check = self.y_np, np.take, self._check
        record = self.recorder.record
        propagation = self._ops(sched.propagation_order) * sched.propagation_passes
        step_ops = self._ops(sched.step_order)
        jacobi = sched.algorithm == "jacobi"
        if jacobi:
            # feedthrough instances get their inputs in the propagation
            set_before = [op for op in step_ops if op[0].name not in sched.propagation_order and op[5]]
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
                    for s, set_real, get_real, _, c, n_in, in_vr, in_val, in_np, in_src, n_out, out_vr, out_val in propagation:
                        if n_in:
                            take(y, in_src, out=in_np, mode="clip")
                            status = set_real(c, in_vr, n_in, in_val)
                            if status:
                                check(status, s, "fmi2SetReal")
                        if n_out:
                            status = get_real(c, out_vr, n_out, out_val)
                            if status:
                                check(status, s, "fmi2GetReal")
                if k % every == 0 or k == n_steps:
                    record(t)
                if progress is not None and k % progress_every == 0:
                    progress(t)
                if k == n_steps:
                    break
                if jacobi:
                    for s, set_real, _, _, c, n_in, in_vr, in_val, in_np, in_src, _, _, _ in set_before:
                        take(y, in_src, out=in_np, mode="clip")
                        status = set_real(c, in_vr, n_in, in_val)
                        if status:
                            check(status, s, "fmi2SetReal")
                    for s, _, _, do_step, c, _, _, _, _, _, _, _, _ in step_ops:
                        status = do_step(c, t, h, 1)
                        if status:
                            check(status, s, "fmi2DoStep")
                    for s, _, get_real, _, c, _, _, _, _, _, n_out, out_vr, out_val in read_after:
                        if n_out:
                            status = get_real(c, out_vr, n_out, out_val)
                            if status:
                                check(status, s, "fmi2GetReal")
                else:
                    for s, set_real, get_real, do_step, c, n_in, in_vr, in_val, in_np, in_src, n_out, out_vr, out_val in step_ops:
                        if n_in:
                            take(y, in_src, out=in_np, mode="clip")
                            status = set_real(c, in_vr, n_in, in_val)
                            if status:
                                check(status, s, "fmi2SetReal")
                        status = do_step(c, t, h, 1)
                        if status:
                            check(status, s, "fmi2DoStep")
                        if n_out:
                            status = get_real(c, out_vr, n_out, out_val)
                            if status:
                                check(status, s, "fmi2GetReal")
                k += 1
                self.steps_done = k
        finally:
            self.stepping_wall_time = _time.perf_counter() - wall0
        if progress is not None:
            progress(t0 + n_steps * h)
        for slave in self.slaves.values():
            fmu = slave.fmu
            self._call(slave, "fmi2Terminate", fmu.fmi2Terminate, fmu.component)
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
