"""The generic metrics of a run, the part of metrics.json the master writes itself.

``run_metrics`` gathers them from a master at the end of its run (or when it failed or was
interrupted): scenario, status (``RunStatus``) and error, the algorithm, step and times, the
master steps done, the simulated time and the stepping wall time (and their ratio), the FMU
warnings, the stepping order, each instance's FMI version, the parameter values, each
instance's FMU (model identifier), the connections (as "a.y -> b.u"), each instance's FMU file
name and the tool that generated it (``fmu_files``: native C or pythonfmu; the file's SHA-256 is in
the experiment identity); when they
apply, the step multipliers, the predictor-corrector's corrections and error estimate, the
step-size control's summary (``step_control.step_size_metrics``), an FMU-requested termination and
the profile. The domain metrics are added afterwards by the registered hooks
(``recorder.add_domain_metrics``).
"""
from __future__ import annotations

from .step_control import step_size_metrics
from ..core.status import RunStatus

from .run_identity import experiment_identity

__all__ = ["run_metrics"]


def _model_identifier(instance) -> str:
    """The FMU's model identifier (its co-simulation one, else its model name)."""
    md = instance.model_description
    cs = getattr(md, "coSimulation", None)
    return str(getattr(cs, "modelIdentifier", None) or getattr(md, "modelName", "") or "")


def _generation_tool(instance) -> str:
    """The FMU's ``generationTool`` (e.g. "quadrotor-fmi 0.1.0 (native C)"), "" if it names none."""
    return str(getattr(instance.model_description, "generationTool", None) or "")


def run_metrics(master, status: RunStatus, error: str | None = None) -> dict:
    """The generic run metrics of ``master`` (see the module docstring).

    Parameters
    ----------
    master : orchestrator.master.runner.Master
        The master, after (or during) its run.
    status : RunStatus
        How the run ended.
    error : str, optional
        What stopped it.

    Returns
    -------
    dict
        The metrics, in the order metrics.json lists them.
    """
    exp = master.experiment
    simulated = master.simulated_time
    wall = master.stepping_wall_time
    metrics = {
        "scenario": master.system.name,
        "status": status,
        "error": error,
        "algorithm": master.schedule.algorithm,
        "step_s": exp.step,
        "start_time_s": exp.start_time,
        "stop_time_s": exp.stop_time,
        "master_steps": master.steps_done,
        "simulated_time_s": simulated,
        "stepping_wall_time_s": wall,
        "sim_seconds_per_wall_second": simulated / wall if wall > 0 else None,
        "fmu_warnings": master.warning_count,
        "step_order": master.schedule.step_order,
        "fmi_versions": {name: f"{unit.api.fmi}.0" for name, unit in master.units.items()},
        "parameters": master.system.parameter_values,
        "instances": {name: _model_identifier(inst) for name, inst in master.system.instances.items()},
        "connections": [str(c) for c in master.system.connections],
        "fmu_files": {name: {"file": inst.fmu.name, "generation_tool": _generation_tool(inst)}
                      for name, inst in master.system.instances.items()},
        "rows": master.recorder.n,
        "experiment_identity": experiment_identity(master.system),
        "loop": {"used": master.loop_used, "reason": master.loop_reason},
    }
    multipliers = {name: s.multiplier for name, s in master.units.items() if s.multiplier != 1}
    if multipliers:
        metrics["step_multipliers"] = multipliers
    if master.algorithm is not None:
        metrics.update(master.algorithm.metrics())
    if getattr(exp, "tolerance", None) is not None:
        metrics["step_size_control"] = step_size_metrics(exp.tolerance, master.step_log, master.rejected_steps)
    if master.termination is not None:
        metrics["termination"] = {"instance": master.termination.instance, "time_s": master.termination.time}
    if master.profile_data is not None:
        metrics["profile"] = master.profile_data
    return metrics
