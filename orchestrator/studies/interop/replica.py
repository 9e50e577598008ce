"""``plain_jacobi``: the tools' calling order written out on fmpy."""
from __future__ import annotations

import logging
import shutil
import time as _time

import numpy as np

from ...results.recorder import Results
from ...fmi.slaves import release_pythonfmu
from .common import check_steps, parameter_items, tool_results

log = logging.getLogger("orchestrator.studies.interop")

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

    Parameters
    ----------
    system : System
        A validated system with Real connections only; its FMUs are extracted and run through
        fmpy's FMI 2 co-simulation interface, with the parameter and input start values set in
        initialization mode.
    columns : list of str
        The ``<instance>.<output>`` Real outputs to record.
    initial_inputs : {"propagated", "zero"}, default "propagated"
        The inputs of the first step (see above).
    time : {"exact", "accumulated", "nanoseconds"}, default "exact"
        How the communication points are computed (see above).
    reread : bool, default False
        Set the inputs and read the outputs once more after each step's transfer, and record
        those values (see above).

    Returns
    -------
    Results
        The columns at t_1 .. t_n = t0 + k h (the nominal times, whatever ``time`` is), source
        ``"plain Jacobi (...)"`` naming the options.

    Raises
    ------
    ValueError
        If ``initial_inputs`` or ``time`` is not one of the values above.
    ToolError
        If a connection is not Real.
    fmpy.fmi1.FMICallException
        If an FMI call fails (fmpy's own error, passed on; the FMUs are freed in any case).
    """
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    if initial_inputs not in ("propagated", "zero") or time not in ("exact", "accumulated", "nanoseconds"):
        raise ValueError(f"initial_inputs={initial_inputs!r}, time={time!r}")
    n, t0, h = check_steps(system)
    exp = system.experiment
    names = list(system.instances)
    index = {}
    for inst in system.instances.values():
        for o in inst.real_outputs:
            index[(inst.name, o)] = len(index)
    y = np.zeros(len(index))
    units = []
    wall0 = _time.perf_counter()
    try:
        for name in names:
            inst = system.instances[name]
            md = inst.model_description
            unzipdir = extract(str(inst.fmu))
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=name)
            units.append((name, fmu, unzipdir))
            fmu.instantiate()
            fmu.setupExperiment(startTime=t0, stopTime=exp.stop_time)
            fmu.enterInitializationMode()
            for _, var, value in (item for item in parameter_items(system) if item[0].name == name):
                setter = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Enumeration": fmu.setInteger,
                          "Boolean": fmu.setBoolean, "String": fmu.setString}[var.type]
                setter([var.value_reference], [value])
            fmu.exitInitializationMode()
        wiring = []
        for (name, fmu, _) in units:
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
            for _ in range(len(units)):       # enough passes for any acyclic feedthrough chain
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
        for _, fmu, _ in units:
            fmu.terminate()
    finally:
        for _, fmu, unzipdir in units:
            try:
                fmu.fmi2FreeInstance(fmu.component)
                release_pythonfmu(fmu.dll)
                fmu.freeLibrary()
            except Exception as exc:        # cleanup goes on for the others
                log.warning("freeing %s failed: %s", fmu.instanceName, exc)
            shutil.rmtree(unzipdir, ignore_errors=True)
    label = f"plain Jacobi ({initial_inputs} initial inputs, {time} time{', reread' if reread else ''})"
    return tool_results(label, t0 + h * np.arange(1, n + 1), list(columns), data, _time.perf_counter() - wall0)


