"""The other masters' runs of an exported SSP archive: libcosim, ecos and fmpy.ssp."""
from __future__ import annotations

import shutil
import time as _time
from pathlib import Path
from typing import Callable

import numpy as np

from ...core.errors import ToolError
from ...results.recorder import Results
from ...fmi.slaves import release_pythonfmu
from .common import INSTALL_HINTS, ToolUnavailable, check_applied, check_steps, parameter_items, tool_results

def run_libcosim(ssp_path: str | Path, system, columns: list[str]) -> Results:
    """Run the archive in libcosim (``from_ssp_file``, fixed step in integer nanoseconds).

    libcosim applies the SSD's ParameterBindings itself; after the first step the Real,
    Integer and Enumeration parameter and input start values are read back and compared with
    the system's.

    Parameters
    ----------
    ssp_path : str or pathlib.Path
        The SSP archive of ``system`` (``orchestrator.ssp.export_ssp``).
    system : System
        The validated system the archive was exported from; its experiment gives the start
        time, the step and the number of steps, its instances the parameter and input start
        values that are checked.
    columns : list of str
        The ``<instance>.<output>`` Real outputs to record.

    Returns
    -------
    Results
        The columns at the communication points t_1 .. t_n (``tool_results``, source
        ``"libcosim"``).

    Raises
    ------
    ToolUnavailable
        If libcosimpy cannot be imported.
    ToolError
        If a connection is not Real, the step is not a whole number of nanoseconds, libcosim
        cannot load the archive, a step fails, or a read-back value differs from the system's.
    """
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy._internal import get_last_error_message
    except Exception as exc:
        raise ToolUnavailable(f"libcosimpy cannot be loaded ({exc}); {INSTALL_HINTS['libcosim']}") from None
    n, t0, h = check_steps(system)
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
    cosim_ids = {}   # per instance: libcosim's index of it and its variables' value references
    for inst in system.instances.values():
        index = execution.slave_index_from_instance_name(inst.name)
        references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        cosim_ids[inst.name] = (index, references)
    picks = []   # per instance with recorded columns: (libcosim index, value references, column positions)
    for name, (index, references) in cosim_ids.items():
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
            for inst, var, value in parameter_items(system):
                index, references = cosim_ids[inst.name]
                get = observer.last_real_values if var.type == "Real" else observer.last_integer_values
                if var.type in ("Real", "Integer", "Enumeration"):
                    read_back[f"{inst.name}.{var.name}"] = get(index, [references[var.name]])[0]
            check_applied("libcosim", read_back, system)
    wall = _time.perf_counter() - wall0
    del observer, execution
    return tool_results("libcosim", t0 + h * np.arange(1, n + 1), list(columns), data, wall)


def run_ecos(ssp_path: str | Path, system, columns: list[str]) -> Results:
    """Run the archive in ecos (``EcosSimulation(ssp_path=...)``); the parameter values are set
    explicitly before ``init`` because ecos ignores the inline ParameterBindings.

    The Real, Integer and Enumeration values are read back after ``init`` and compared with
    the system's; the simulation is freed in any case.

    Parameters
    ----------
    ssp_path : str or pathlib.Path
        The SSP archive of ``system`` (``orchestrator.ssp.export_ssp``).
    system : System
        The validated system the archive was exported from; its experiment gives the start
        time, the step and the number of steps, its instances the parameter and input start
        values, set by name (``<instance>::<variable>``).
    columns : list of str
        The ``<instance>.<output>`` Real outputs to record.

    Returns
    -------
    Results
        The columns at the communication points t_1 .. t_n (``tool_results``, source
        ``"ecos"``).

    Raises
    ------
    ToolUnavailable
        If ecospy (or the libtbb12 it needs) cannot be loaded.
    ToolError
        If a connection is not Real, ecos cannot load the archive, ``init`` fails, a read-back
        value differs from the system's, or ecos raises while running (its message included).
    """
    try:
        from ecospy.EcosSimulation import EcosSimulation
    except Exception as exc:
        raise ToolUnavailable(f"ecospy cannot be loaded ({exc}); {INSTALL_HINTS['ecos']}") from None
    n, t0, h = check_steps(system)
    wall0 = _time.perf_counter()
    try:
        sim = EcosSimulation(ssp_path=str(ssp_path), step_size=h)
    except Exception as exc:
        raise ToolError(f"ecos cannot load {ssp_path}: {exc}") from None
    try:
        for inst, var, value in parameter_items(system):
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
        for inst, var, value in parameter_items(system):
            identifier = f"{inst.name}::{var.name}"
            if var.type == "Real":
                read_back[f"{inst.name}.{var.name}"] = sim.get_real(identifier)
            elif var.type in ("Integer", "Enumeration"):
                read_back[f"{inst.name}.{var.name}"] = sim.get_integer(identifier)
        check_applied("ecos", read_back, system)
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
    its ``parameter_set`` (it ignores the SSD's ParameterBindings).

    While it runs, ``fmpy.ssp.simulation.free_fmu`` is replaced by one that also releases the
    pythonfmu FMUs' Python state before unloading them (``release_pythonfmu``); the original
    is restored afterwards.

    Parameters
    ----------
    ssp_path : str or pathlib.Path
        The SSP archive of ``system`` (``orchestrator.ssp.export_ssp``).
    system : System
        The validated system the archive was exported from; its experiment gives the start
        time, the step and the number of steps, its instances the parameter and input start
        values (passed as ``<instance>.<variable>`` parameters).
    columns : list of str
        The ``<instance>.<output>`` Real outputs to record.

    Returns
    -------
    Results
        The columns at the communication points t_1 .. t_n (``tool_results``, source
        ``"fmpy-ssp"``); fmpy labels each row with the start of its step, the times here are
        the ends.

    Raises
    ------
    ToolUnavailable
        If fmpy.ssp cannot be imported.
    ToolError
        If a connection is not Real, ``simulate_ssp`` raises (its message included) or it makes
        a number of steps other than the experiment's.
    """
    try:
        from fmpy.ssp import simulation as fmpy_ssp
        from fmpy.ssp.ssd import Parameter, ParameterSet
    except Exception as exc:
        raise ToolUnavailable(f"fmpy.ssp cannot be loaded ({exc}); {INSTALL_HINTS['fmpy-ssp']}") from None
    n, t0, h = check_steps(system)
    parameter_set = ParameterSet()
    parameter_set.parameters = []
    for inst, var, value in parameter_items(system):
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

