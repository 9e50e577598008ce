"""The FMU capabilities a system's master needs: the ``<CoSimulation>`` flags, checked.

Above the model layer; below the loader.
"""
from __future__ import annotations

from typing import Callable, Mapping

from .model import Experiment, Instance

__all__ = ["check_capabilities"]


def check_capabilities(instances: Mapping[str, Instance], experiment: Experiment, problem: Callable[..., None],
                       warnings: list) -> None:
    """Check the capability flags of ``<CoSimulation>`` (FMI 2.0 and 3.0) that the chosen master needs.

    Step-size control (``tolerance``) varies the communication step: each FMU must declare
    canHandleVariableCommunicationStepSize. It rejects a step by setting every FMU back to its
    saved state: without canGetAndSetFMUstate on every FMU no step is rejected (the step only
    adapts for the next one), a warning naming the FMUs. canBeInstantiatedOnlyOncePerProcess: at
    most one instance of such an FMU per system (every instance of a run lives in one process; a
    sweep's worker processes run one system at a time and free its instances before the next; see
    docs/fmi-support.md for Dask clusters). needsExecutionTool: a warning, the master cannot know
    whether the tool is installed. (The predictor-corrector's corrector without
    canGetAndSetFMUstate steps that FMU once, uncorrected, and says so at run time.)

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances read.
    experiment : Experiment
        The master's settings.
    problem : callable
        ``problem(message, instance)``.
    warnings : list of str
        Gets the warnings.
    """
    if experiment.tolerance is not None:
        stateless = []
        for inst in instances.values():
            cs = inst.model_description.coSimulation
            if not getattr(cs, "canHandleVariableCommunicationStepSize", False):
                problem(f"step-size control (tolerance = {experiment.tolerance:g}) varies the communication step, "
                        f"but its FMU '{inst.fmu.name}' does not declare canHandleVariableCommunicationStepSize = "
                        "true; run without tolerance (fixed step)", inst.name)
            if not getattr(cs, "canGetAndSetFMUstate", False):
                stateless.append(f"{inst.name} ('{inst.fmu.name}')")
        if stateless:
            warnings.append(f"step-size control cannot reject a step: {', '.join(stateless)} do(es) not declare "
                            "canGetAndSetFMUstate = true, so the step only adapts for the next one")
    once: dict[tuple, list[str]] = {}
    for inst in instances.values():
        md = inst.model_description
        if getattr(md.coSimulation, "canBeInstantiatedOnlyOncePerProcess", False):
            once.setdefault((md.guid, md.coSimulation.modelIdentifier), []).append(inst.name)
    for names in once.values():
        if len(names) > 1:
            fmu = instances[names[0]].fmu.name
            problem(f"its FMU '{fmu}' declares canBeInstantiatedOnlyOncePerProcess, but the system has "
                    f"{len(names)} instances of it ({', '.join(names)}) and runs them all in one process",
                    names[1])
    for inst in instances.values():
        if getattr(inst.model_description.coSimulation, "needsExecutionTool", False):
            warnings.append(f"{inst.name}: its FMU '{inst.fmu.name}' declares needsExecutionTool = true: it runs "
                            "only where its simulation tool is installed (and licensed); if it fails to "
                            "instantiate, that is the likely cause")
