"""Studies of many runs: sweeps, the paper's experiments, robustness maps, cross-tool checks.

Modules:

``sweep``          ``run_sweep``: a grid of parameter values (and seeds), one run per point
``sweep_summary``  a sweep's summary.json/.csv and its statistics over seeds
``executors``      where the points run (local processes, a Dask cluster)
``pool``           the local worker processes, crash-proof (``run_tasks``)
``isolation``      one run in a child process (``run_in_child``)
``robustness``     the robustness map over mass scales and epsilons (``run_robustness``)
``paper``          every experiment of the paper in one command (``run_paper``)
``interop/``       the same system in other co-simulation masters (``cross_check``)

Public names (importable from ``orchestrator.studies``, each loaded on first use): see ``__all__``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "sweep": ("run_sweep", "parse_grid", "grid_points", "point_folder", "seed_list"),
    "sweep_summary": ("describe_values", "seed_statistics", "statistics_table", "write_summary"),
    "executors": ("EXECUTORS", "check_executor", "run_on_dask", "run_point"),
    "pool": ("Crash", "Raised", "run_tasks"),
    "isolation": ("ChildDied", "run_in_child"),
    "robustness": ("run_robustness",),
    "paper": ("run_paper",),
    "interop": ("cross_check",),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
