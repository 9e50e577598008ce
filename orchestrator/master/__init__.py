"""The co-simulation master: one run of a ``System``, from instantiation to the recorded results.

Modules:

``runner``        ``Master`` (the life cycle, the status handling, the loop over the steps) and
                  ``run``
``algorithms/``   one module per master algorithm (Gauss-Seidel, Jacobi, predictor-corrector)
                  and ``ALGORITHMS``, the registry
``coupling``      ``Coupling``: the instances' FMI calls resolved once into ops
``buffers``       ``OutputBuffer``: the system-wide output buffer
``step_control``  the adaptive step-size control (``run_adaptive``) and the recording grid
``profiling``     the per-call timings (``ProfiledCoupling``)
``run_metrics``   the generic metrics of a run (status, steps, timings)
``run_identity``  what makes two runs the same experiment (``experiment_identity``, for --resume)
``nonfinite``     no silent NaN: the check of the output buffer (``FiniteCheck``, ``NonFiniteOutput``)
``failure``       what made a run fail, and its report (``describe_failure``, ``breakdown``)

Words: a *unit* (``Master.units``, ``Op.unit``) is one FMU instance as the master drives it, the
FMI layer's ``fmi.slaves.Slave`` (FMI 2.0's own word for it is used in ``orchestrator.fmi`` only).
An *instance* is the system description's ``system.Instance`` (its FMU, parameters, wiring).

Public names (importable from ``orchestrator.master``, each loaded on first use): see ``__all__``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "runner": ("Master", "run"),
    "algorithms": ("ALGORITHMS", "GaussSeidel", "Jacobi", "PredictorCorrector", "error_norm"),
    "coupling": ("Coupling", "Op"),
    "buffers": ("OutputBuffer", "build_buffer"),
    "step_control": ("record_times", "run_adaptive", "step_size_metrics"),
    "profiling": ("ProfiledCoupling", "profile_summary"),
    "run_identity": ("experiment_identity",),
    "nonfinite": ("FiniteCheck", "NonFiniteOutput"),
    "failure": ("failure_reason", "failure_condition", "condition_of", "breakdown", "describe_failure",
                "finite_or_none"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
