"""Cross-tool runs: the same system, exported as SSP, in co-simulation masters nobody here wrote.

``cross_check(system, "libcosim")`` exports ``system`` to an SSP archive, runs it in the tool
and in this orchestrator (both Jacobi, the same step) and compares the trajectories::

    python -m orchestrator cross-check paper-ideal --tool libcosim --stop-time 20

Tools (each is optional; ``ToolUnavailable`` says what to install):

``libcosim``  the Open Simulation Platform's libcosim (``pip install libcosimpy``), from the
              ``.ssp`` (``CosimExecution.from_ssp_file``). Its times are integer
              nanoseconds: the step is passed as ``round(step * 1e9)`` (a float step such as
              0.001 silently becomes 0 and crashes). It applies the SSD's component
              ParameterBindings; the values are read back and checked.
``ecos``      ecos (``pip install ecospy``; needs Debian's ``libtbb12``), from the ``.ssp``.
              It ignores inline ParameterBindings, so every parameter and input start value
              is set explicitly (``set_real``/``set_integer`` before ``init``) and read back.
``fmpy-ssp``  fmpy's ``fmpy.ssp.simulation.simulate_ssp`` (fixed-step Jacobi). It ignores
              ParameterBindings: the values go in as its ``parameter_set`` argument.

What the tools do differently (measured; see the README's Interoperability section): all
three are Jacobi masters that set each FMU's inputs from the outputs read right after the
previous ``doStep``. None resolves direct feedthrough at the communication point, which the
orchestrator's Jacobi does (module ``master``): there a feedthrough block's output at t_k is
recomputed from its inputs at t_k before the blocks it feeds step, while in the tools it is
the value read after the block's own step, computed from its inputs at t_(k-1). Every
feedthrough block in a chain therefore adds one step of delay, a difference of first order
in the step (it halves when the step halves). fmpy.ssp also starts every input at 0.0
instead of the connected output's initial value, and ecos and fmpy.ssp accumulate the time
(``t += h``) where libcosim counts integer nanoseconds and the orchestrator computes
``t0 + k h``; both only move the communication points by rounding.

``plain_jacobi`` is that calling order written out on fmpy (no feedthrough resolution,
initial inputs consistent or zero, the tool's time arithmetic); it reproduces each tool's
trajectories, which shows the calling order is the whole difference.
"""
from __future__ import annotations

import ctypes
import logging
import shutil
import tempfile
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from .errors import ToolError
from .recorder import Results
from .slaves import release_pythonfmu

log = logging.getLogger(__name__)

TOOLS = ("libcosim", "ecos", "fmpy-ssp")
INSTALL_HINTS = {
    "libcosim": "pip install libcosimpy",
    "ecos": "pip install ecospy  (and, on Debian/Ubuntu: apt-get install -y libtbb12)",
    "fmpy-ssp": "pip install fmpy lxml",
}
#: How each tool's calling order is reproduced by ``plain_jacobi``:
#: (initial inputs, time arithmetic, outputs read again after the inputs are set).
TOOL_CALLING_ORDER = {
    "libcosim": ("propagated", "nanoseconds", False),
    "ecos": ("propagated", "accumulated", True),
    "fmpy-ssp": ("zero", "accumulated", False),
}


class ToolUnavailable(RuntimeError):
    """The tool's Python package (or a library it needs) cannot be loaded."""


def tool_results(source: str, time: np.ndarray, columns: list[str], data: np.ndarray,
                 wall_time_s: float = 0.0) -> Results:
    """The values one master computed at the communication points t_1 .. t_n (after each step).

    Parameters
    ----------
    source : str
        Which master computed them (``"libcosim"``, ``"orchestrator (jacobi)"``, ...).
    time : numpy.ndarray
        The communication points, s.
    columns : list of str
        ``<instance>.<output>`` names.
    data : numpy.ndarray
        The values, shape ``(len(time), len(columns))``.
    wall_time_s : float, optional
        Wall-clock time of the run, s.

    Returns
    -------
    Results
        The values, with ``metrics = {"source": source, "wall_time_s": wall_time_s}``.
    """
    return Results(time, list(columns), data, {"source": source, "wall_time_s": float(wall_time_s)})


@dataclass
class CrossCheck:
    """Outcome of ``cross_check``: differences in m (positions) and in the columns' units."""

    tool: str
    scenario: str
    stop_time: float
    step: float
    columns: list[str]
    position_columns: list[str]
    max_position_difference: float            # tool vs orchestrator (Jacobi), m
    max_difference: dict[str, float]          # per column, tool vs orchestrator
    max_position_difference_plain: float | None = None   # tool vs plain_jacobi replica of its calling order, m
    wall_time_s: dict[str, float] = field(default_factory=dict)
    tool_run: Results | None = field(default=None, repr=False)
    orchestrator_run: Results | None = field(default=None, repr=False)

    def max_position_difference_after(self, t: float) -> float:
        """max |position difference| over the communication points at or after ``t`` (s), m."""
        keep = self.tool_run.time >= t - 1e-9 * self.step
        a = np.column_stack([self.tool_run[c][keep] for c in self.position_columns])
        b = np.column_stack([self.orchestrator_run[c][keep] for c in self.position_columns])
        return float(np.max(np.abs(a - b))) if a.size else 0.0

    def summary(self) -> str:
        lines = [f"{self.scenario}, {self.stop_time:g} s at a {self.step:g} s step, Jacobi:",
                 f"  {self.tool} vs orchestrator: max |position difference| = {self.max_position_difference:.3e} m"
                 f" ({', '.join(self.position_columns)})"]
        if self.max_position_difference_plain is not None:
            initial, clock, reread = TOOL_CALLING_ORDER[self.tool]
            lines.append(f"  {self.tool} vs plain Jacobi without feedthrough resolution (initial inputs {initial},"
                         f" {clock} time{', outputs read again after the inputs are set' if reread else ''}):"
                         f" {self.max_position_difference_plain:.3e} m")
        lines.append("  wall time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.wall_time_s.items()))
        return "\n".join(lines)


# --------------------------------------------------------------------------- helpers

def position_columns(system) -> list[str]:
    """``<plant>.x/y/z`` of every instance with outputs x, y, z that are not a measurement of them
    (the Quadrotor, not the Sensor with its inputs ``x_in ...``)."""
    columns = []
    for inst in system.instances.values():
        if all(v in inst.real_outputs for v in ("x", "y", "z")) and "x_in" not in inst.inputs:
            columns += [f"{inst.name}.{v}" for v in ("x", "y", "z")]
    return columns


def _all_outputs(system) -> list[str]:
    return [f"{i.name}.{o}" for i in system.instances.values() for o in i.real_outputs]


def _check_steps(system) -> tuple[int, float, float]:
    """(steps, start time, step); a ToolError for a system the cross-checks do not drive: they
    compare Real trajectories and wire Real connections only (docs/fmi-support.md)."""
    for c in system.connections:
        kind = system.instances[c.source].variables[c.source_variable].type
        if kind != "Real":
            raise ToolError(f"connection '{c}' is {kind}: the cross-tool checks handle Real connections only")
    exp = system.experiment
    return exp.n_steps, exp.start_time, exp.step


def _parameter_items(system):
    """(instance, variable, value) of every parameter and input start value the system sets."""
    for inst in system.instances.values():
        for name, value in {**inst.start_values, **inst.parameters}.items():
            yield inst, inst.variables[name], value


def _check_applied(tool: str, read_back: dict[str, float], system) -> None:
    wrong = []
    for inst, var, value in _parameter_items(system):
        key = f"{inst.name}.{var.name}"
        if key in read_back and read_back[key] != value:
            wrong.append(f"{key} = {read_back[key]!r}, expected {value!r}")
    if wrong:
        raise ToolError(f"{tool} did not apply the parameter values: " + "; ".join(wrong))


# --------------------------------------------------------------------------- tools

def run_libcosim(ssp_path: str | Path, system, columns: list[str]) -> Results:
    """Run the archive in libcosim (``from_ssp_file``, fixed step in integer nanoseconds)."""
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy._internal import get_last_error_message
    except Exception as exc:
        raise ToolUnavailable(f"libcosimpy cannot be loaded ({exc}); {INSTALL_HINTS['libcosim']}") from None
    n, t0, h = _check_steps(system)
    step_ns = round(h * 1e9)
    if step_ns <= 0 or abs(step_ns - h * 1e9) > 1e-6 * h * 1e9:
        raise ToolError(f"libcosim counts integer nanoseconds; a step of {h} s is not a whole number of them")
    log_output_level(CosimLogLevel.WARNING)
    wall0 = _time.perf_counter()
    try:
        execution = CosimExecution.from_ssp_file(str(ssp_path), step_size=step_ns)
    except AssertionError:
        raise ToolError(f"libcosim cannot load {ssp_path}: {get_last_error_message()}") from None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {}
    for inst in system.instances.values():
        index = execution.slave_index_from_instance_name(inst.name)
        references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        slaves[inst.name] = (index, references)
    picks = []   # per instance with recorded columns: (slave index, value references, column positions)
    for name, (index, references) in slaves.items():
        wanted = [(j, c.split(".", 1)[1]) for j, c in enumerate(columns) if c.split(".", 1)[0] == name]
        if wanted:
            picks.append((index, [references[v] for _, v in wanted], [j for j, _ in wanted]))
    data = np.empty((n, len(columns)))
    for k in range(n):
        if not execution.step(1):
            raise ToolError(f"libcosim: step {k + 1} failed at t = {t0 + k * h:g} s: {get_last_error_message()}")
        row = data[k]
        for index, references, positions in picks:
            row[positions] = observer.last_real_values(index, references)
        if k == 0:
            read_back = {}
            for inst, var, value in _parameter_items(system):
                index, references = slaves[inst.name]
                get = observer.last_real_values if var.type == "Real" else observer.last_integer_values
                if var.type in ("Real", "Integer", "Enumeration"):
                    read_back[f"{inst.name}.{var.name}"] = get(index, [references[var.name]])[0]
            _check_applied("libcosim", read_back, system)
    wall = _time.perf_counter() - wall0
    del observer, execution
    return tool_results("libcosim", t0 + h * np.arange(1, n + 1), list(columns), data, wall)


def run_ecos(ssp_path: str | Path, system, columns: list[str]) -> Results:
    """Run the archive in ecos (``EcosSimulation(ssp_path=...)``); the parameter values are set
    explicitly before ``init`` because ecos ignores the inline ParameterBindings."""
    try:
        from ecospy.EcosSimulation import EcosSimulation
    except Exception as exc:
        raise ToolUnavailable(f"ecospy cannot be loaded ({exc}); {INSTALL_HINTS['ecos']}") from None
    n, t0, h = _check_steps(system)
    wall0 = _time.perf_counter()
    try:
        sim = EcosSimulation(ssp_path=str(ssp_path), step_size=h)
    except Exception as exc:
        raise ToolError(f"ecos cannot load {ssp_path}: {exc}") from None
    try:
        for inst, var, value in _parameter_items(system):
            identifier = f"{inst.name}::{var.name}"
            if var.type == "Real":
                sim.set_real(identifier, float(value))
            elif var.type in ("Integer", "Enumeration"):
                sim.set_integer(identifier, int(value))
            elif var.type == "Boolean":
                sim.set_bool(identifier, bool(value))
            else:
                sim.set_string(identifier, str(value))
        if not sim.init(start_time=t0):
            raise ToolError("ecos: init failed")
        read_back = {}
        for inst, var, value in _parameter_items(system):
            identifier = f"{inst.name}::{var.name}"
            if var.type == "Real":
                read_back[f"{inst.name}.{var.name}"] = sim.get_real(identifier)
            elif var.type in ("Integer", "Enumeration"):
                read_back[f"{inst.name}.{var.name}"] = sim.get_integer(identifier)
        _check_applied("ecos", read_back, system)
        identifiers = [c.replace(".", "::", 1) for c in columns]
        get_real = sim.get_real
        data = np.empty((n, len(columns)))
        for k in range(n):
            sim.step()
            data[k] = [get_real(i) for i in identifiers]
        sim.terminate()
    except ToolError:
        raise
    except Exception as exc:
        raise ToolError(f"ecos: {exc}") from None
    finally:
        sim.free()
    return tool_results("ecos", t0 + h * np.arange(1, n + 1), list(columns), data, _time.perf_counter() - wall0)


def run_fmpy_ssp(ssp_path: str | Path, system, columns: list[str]) -> Results:
    """Run the archive with ``fmpy.ssp.simulation.simulate_ssp``; the parameter values go in as
    its ``parameter_set`` (it ignores the SSD's ParameterBindings)."""
    try:
        from fmpy.ssp import simulation as fmpy_ssp
        from fmpy.ssp.ssd import Parameter, ParameterSet
    except Exception as exc:
        raise ToolUnavailable(f"fmpy.ssp cannot be loaded ({exc}); {INSTALL_HINTS['fmpy-ssp']}") from None
    n, t0, h = _check_steps(system)
    parameter_set = ParameterSet()
    parameter_set.parameters = []
    for inst, var, value in _parameter_items(system):
        parameter = Parameter()
        parameter.name = f"{inst.name}.{var.name}"
        parameter.type = var.type
        parameter.value = value
        parameter_set.parameters.append(parameter)

    original_free = fmpy_ssp.free_fmu

    def free_fmu(component):
        # fmpy.ssp's own free_fmu, with the pythonfmu release between freeing and unloading
        fmu = component.fmu
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)
        release_pythonfmu(fmu.dll)
        fmu.freeLibrary()
        shutil.rmtree(component.unzipdir, ignore_errors=True)

    fmpy_ssp.free_fmu = free_fmu       # restored below; simulate_ssp offers no other hook
    wall0 = _time.perf_counter()
    try:
        # the loop runs while t < stop_time with t accumulated: stop half a step early so that
        # rounding cannot add a step
        rows = fmpy_ssp.simulate_ssp(str(ssp_path), start_time=t0, stop_time=t0 + (n - 0.5) * h, step_size=h,
                                     parameter_set=parameter_set)
    except Exception as exc:
        raise ToolError(f"fmpy.ssp: {exc}") from None
    finally:
        fmpy_ssp.free_fmu = original_free
    wall = _time.perf_counter() - wall0
    if len(rows) != n:
        raise ToolError(f"fmpy.ssp made {len(rows)} steps, expected {n}")
    # a row is labelled with the start of its step but holds the outputs at its end
    data = np.column_stack([rows[c] for c in columns]) if columns else np.empty((n, 0))
    return tool_results("fmpy-ssp", t0 + h * np.arange(1, n + 1), list(columns), data, wall)


TOOL_RUNNERS: dict[str, Callable] = {"libcosim": run_libcosim, "ecos": run_ecos, "fmpy-ssp": run_fmpy_ssp}


# --------------------------------------------------------------------------- references

def run_orchestrator(system, columns: list[str]) -> Results:
    """This orchestrator's run of ``system`` (its experiment's algorithm), every step recorded."""
    from .master import run
    from .system import Experiment
    from dataclasses import replace

    exp = system.experiment
    recorded = replace(system, experiment=Experiment(stop_time=exp.stop_time, start_time=exp.start_time,
                                                     step=exp.step, algorithm=exp.algorithm,
                                                     output_interval=None, record=list(columns)))
    results = run(recorded)
    return tool_results(f"orchestrator ({exp.algorithm})", results.time[1:], list(columns), results.data[1:],
                        results.metrics.get("wall_time_s", 0.0))


def plain_jacobi(system, columns: list[str], *, initial_inputs: str = "propagated",
                 time: str = "exact", reread: bool = False) -> Results:
    """The tools' calling order, on fmpy: a Jacobi master without feedthrough resolution.

    Each step: every instance gets its inputs from the outputs read after the previous step,
    ``doStep``, and its outputs are read. initial_inputs ``"propagated"`` (libcosim, ecos): the
    inputs of the first step are the connected outputs after initialization, propagated through
    the feedthrough blocks; ``"zero"`` (fmpy.ssp): every input starts at 0.0. time:
    ``"exact"`` t_k = t0 + k h, ``"accumulated"`` t += h, ``"nanoseconds"`` t_k = (k round(h 1e9)) / 1e9
    with the step t_(k+1) - t_k (libcosim). reread (ecos): after the outputs are transferred,
    every instance gets its inputs set and its outputs read again (recorded; the next step still
    couples the values read right after the step). For FMUs whose outputs do not depend on
    whether they are read, reread changes nothing but the recorded feedthrough outputs.
    """
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    if initial_inputs not in ("propagated", "zero") or time not in ("exact", "accumulated", "nanoseconds"):
        raise ValueError(f"initial_inputs={initial_inputs!r}, time={time!r}")
    n, t0, h = _check_steps(system)
    exp = system.experiment
    names = list(system.instances)
    index = {}
    for inst in system.instances.values():
        for o in inst.real_outputs:
            index[(inst.name, o)] = len(index)
    y = np.zeros(len(index))
    slaves = []
    wall0 = _time.perf_counter()
    try:
        for name in names:
            inst = system.instances[name]
            md = inst.model_description
            unzipdir = extract(str(inst.fmu))
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=name)
            slaves.append((name, fmu, unzipdir))
            fmu.instantiate()
            fmu.setupExperiment(startTime=t0, stopTime=exp.stop_time)
            fmu.enterInitializationMode()
            for _, var, value in (item for item in _parameter_items(system) if item[0].name == name):
                setter = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Enumeration": fmu.setInteger,
                          "Boolean": fmu.setBoolean, "String": fmu.setString}[var.type]
                setter([var.value_reference], [value])
            fmu.exitInitializationMode()
        wiring = []
        for (name, fmu, _) in slaves:
            inst = system.instances[name]
            conns = [c for c in system.connections if c.target == name]
            in_vr = [inst.variables[c.target_variable].value_reference for c in conns]
            src = np.array([index[(c.source, c.source_variable)] for c in conns], dtype=int)
            all_in_vr = [inst.variables[i].value_reference for i in inst.inputs]
            out_vr = [inst.variables[o].value_reference for o in inst.real_outputs]
            dst = np.array([index[(name, o)] for o in inst.real_outputs], dtype=int)
            wiring.append((fmu, in_vr, src, all_in_vr, out_vr, dst))

        def read_outputs(target):
            for fmu, _, _, _, out_vr, dst in wiring:
                if out_vr:
                    target[dst] = fmu.getReal(out_vr)

        read_outputs(y)
        if initial_inputs == "propagated":
            for _ in range(len(slaves)):       # enough passes for any acyclic feedthrough chain
                for fmu, in_vr, src, _, out_vr, dst in wiring:
                    if in_vr:
                        fmu.setReal(in_vr, list(y[src]))
                    if out_vr:
                        y[dst] = fmu.getReal(out_vr)
        step_ns = round(h * 1e9)
        t = t0
        col = [index[tuple(c.split(".", 1))] for c in columns]
        data = np.empty((n, len(columns)))
        y_next = y.copy()
        for k in range(n):
            dt = h
            if time == "exact":
                t = t0 + k * h
            elif time == "nanoseconds":
                # libcosim: time points in integer ns, converted to s; the step is the difference
                # of the converted end and start points (to_double_duration)
                t = (round(t0 * 1e9) + k * step_ns) / 1e9
                dt = (round(t0 * 1e9) + (k + 1) * step_ns) / 1e9 - t
            for fmu, in_vr, src, all_in_vr, out_vr, dst in wiring:
                if k == 0 and initial_inputs == "zero":
                    if all_in_vr:
                        fmu.setReal(all_in_vr, [0.0] * len(all_in_vr))
                elif in_vr:
                    fmu.setReal(in_vr, list(y[src]))
                fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                if out_vr:
                    y_next[dst] = fmu.getReal(out_vr)
            y[:] = y_next
            if reread:
                recorded = y.copy()
                for fmu, in_vr, src, _, out_vr, dst in wiring:
                    if in_vr:
                        fmu.setReal(in_vr, list(y[src]))
                    if out_vr:
                        recorded[dst] = fmu.getReal(out_vr)
                data[k] = recorded[col]
            else:
                data[k] = y[col]
            if time == "accumulated":
                t += h
        for _, fmu, _ in slaves:
            fmu.terminate()
    finally:
        for _, fmu, unzipdir in slaves:
            try:
                fmu.fmi2FreeInstance(fmu.component)
                release_pythonfmu(fmu.dll)
                fmu.freeLibrary()
            except Exception as exc:        # cleanup goes on for the others
                log.warning("freeing %s failed: %s", fmu.instanceName, exc)
            shutil.rmtree(unzipdir, ignore_errors=True)
    label = f"plain Jacobi ({initial_inputs} initial inputs, {time} time{', reread' if reread else ''})"
    return tool_results(label, t0 + h * np.arange(1, n + 1), list(columns), data, _time.perf_counter() - wall0)


# --------------------------------------------------------------------------- cross check

def max_difference(a: Results, b: Results, columns: Iterable[str] | None = None) -> float:
    """max |a - b| over the time points and the columns (default: all of a's)."""
    columns = list(columns) if columns is not None else a.columns
    if len(a.time) != len(b.time):
        raise ValueError(f"{a.metrics.get('source', 'a')} has {len(a.time)} points, "
                         f"{b.metrics.get('source', 'b')} {len(b.time)}")
    if not columns:
        return 0.0
    da = np.column_stack([a[c] for c in columns])
    db = np.column_stack([b[c] for c in columns])
    return float(np.max(np.abs(da - db)))


def cross_check(system, tool: str, *, columns: list[str] | None = None, replica: bool = True,
                work_dir: str | Path | None = None) -> CrossCheck:
    """Run ``system`` (a validated System; its algorithm is forced to Jacobi) in ``tool`` and in
    the orchestrator and compare; with ``replica`` also against ``plain_jacobi`` in the tool's
    calling order. The SSP archive goes into ``work_dir`` (default: a temporary folder)."""
    from dataclasses import replace

    from .ssp import export_ssp

    if tool not in TOOL_RUNNERS:
        raise ValueError(f"unknown tool {tool!r}; choose one of {', '.join(TOOLS)}")
    system = replace(system, experiment=replace(system.experiment, algorithm="jacobi"))
    positions = position_columns(system)
    columns = list(columns) if columns is not None else _all_outputs(system)
    for c in positions:
        if c not in columns:
            columns.append(c)
    with tempfile.TemporaryDirectory(prefix="quadrotor-fmi-interop-") as tmp:
        folder = Path(work_dir) if work_dir is not None else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        ssp_path = export_ssp(system, folder / f"{system.name}.ssp")
        ours = run_orchestrator(system, columns)
        theirs = TOOL_RUNNERS[tool](ssp_path, system, columns)
        plain = None
        if replica:
            initial, clock, reread = TOOL_CALLING_ORDER[tool]
            plain = plain_jacobi(system, columns, initial_inputs=initial, time=clock, reread=reread)
    result = CrossCheck(
        tool=tool, scenario=system.name, stop_time=system.experiment.stop_time, step=system.experiment.step,
        columns=columns, position_columns=positions,
        max_position_difference=max_difference(theirs, ours, positions),
        max_difference={c: max_difference(theirs, ours, [c]) for c in columns},
        max_position_difference_plain=max_difference(theirs, plain, positions) if plain is not None else None,
        wall_time_s={"orchestrator": ours.metrics["wall_time_s"], tool: theirs.metrics["wall_time_s"],
                     **({"plain Jacobi": plain.metrics["wall_time_s"]} if plain is not None else {})},
        tool_run=theirs, orchestrator_run=ours)
    return result
