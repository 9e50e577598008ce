"""The FMI layer: FMU instances ("slaves") behind one interface for FMI 2.0 and 3.0.

The only package that speaks FMI: the others see a ``Slave`` (instantiate, set up, step, get
and set values, save and restore its state, terminate) and never an FMI function.

Modules:

``slaves``        ``Slave``: one FMU instance over fmpy's dll functions, per-version API tables,
                  the FMI status names, ``Termination``
``typed_values``  ``TypedValues``: the non-Real connections in their own C types
``call_status``   ``StatusCheck``: what an FMI call's status means for the run
``fmu_log``       the FMU logger callbacks and their handlers
``fmu_check``     the archive checks before an FMU is loaded (``check_before_load``)

Public names (importable from ``orchestrator.fmi``, each loaded on first use): see ``__all__``.
Imports only ``orchestrator.core``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "slaves": ("Slave", "SlaveState", "Termination", "STATUS_NAMES", "STATUS_NAMES_3", "CONDITION_CATEGORY",
               "condition_of_category", "release_pythonfmu"),
    "typed_values": ("TypedValues",),
    "call_status": ("StatusCheck",),
    "fmu_log": ("Handler", "add_handler", "remove_handler", "callbacks"),
    "fmu_check": ("BrokenFmu", "archive_problems", "check_before_load"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
