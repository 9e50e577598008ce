"""Co-simulation orchestrator: scenario -> system description -> master -> recorder -> results.

Public API (imported lazily, so ``import orchestrator.analysis.metrics`` stays light)::

    from orchestrator import load_system, run, Results
    system = load_system("paper-ideal", parameters={"controller.eps1": 0.4}, stop_time=60)
    results = run(system, out_dir="runs/paper-ideal-eps1-0.4")   # not the Quick start's runs/paper-ideal/
    results["plant.x"]
"""
from __future__ import annotations

_EXPORTS = {
    "load_system": "system", "System": "system", "ConfigurationError": "system",
    "shipped_scenarios": "system",
    "plan_schedule": "system",
    "run": "master.runner", "Master": "master.runner", "SimulationError": "core.errors",
    "Results": "results.recorder",
    "run_sweep": "studies.sweep",
}

__all__ = sorted(_EXPORTS)


#: The names whose use flies the quadrotor: resolving one registers its metrics hook
#: (``analysis.metrics.register_domain_metrics``), so that ``run`` and ``run_sweep`` write the
#: quadrotor's metrics into metrics.json as the command line does.
_FLYING = {"run", "Master", "run_sweep"}


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        if name in _FLYING:
            from .analysis.metrics import register_domain_metrics
            register_domain_metrics()
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")
