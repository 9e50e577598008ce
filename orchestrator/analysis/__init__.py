"""What a run's results mean for the quadrotor: its metrics, and the reference solution.

Modules:

``metrics``    the paper's metrics (RMS errors, t5/t1%, decay rates, forces) of a run
               (``compute``, ``domain_metrics``, registered by the callers that fly the
               quadrotor with ``register_domain_metrics``)
``reference``  the ideal closed loop as one ODE solved by scipy (``run_reference``), the
               monolithic reference the co-simulation is compared with

Public names (importable from ``orchestrator.analysis``, each loaded on first use): see ``__all__``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "metrics": ("compute", "domain_metrics", "register_domain_metrics", "decay_rate", "decay_table", "default_window", "time_stays_below"),
    "reference": ("IdealLoop", "simulate", "loop_from_system", "run_reference"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
