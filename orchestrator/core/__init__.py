"""The lowest layer: what every other package of the orchestrator may use, and that imports none of them.

Modules:

``errors``        the exceptions a user sees (``ConfigurationError``, ``SimulationError``,
                  ``ToolError``, ``BuildError``, all ``OrchestratorError``) and ``Problem``
``status``        ``RunStatus``, how a run ended
``names``         the quadrotor system's instance and variable names and the paper's epsilons
``atomic``        files written whole or not at all (``open_atomic``, ``write_text``)
``signals``       SIGINT/SIGTERM/SIGHUP/SIGQUIT as ``Interrupted``, deferred around critical
                  sections; the watchdog of a call that never returns (``last_words``)
``outlock``       one owner per output folder (``lock``, ``release``, ``FolderBusy``)
``fmi_metadata``  unit exponents and generation times for modelDescription.xml files
``lazy``          the lazy re-exports of the packages' ``__init__`` modules

Public names (importable from ``orchestrator.core``, each loaded on first use): see ``__all__``.
"""
from __future__ import annotations

from .lazy import lazy_exports

_MODULES = {
    "errors": ("OrchestratorError", "Problem", "ConfigurationError", "SimulationError", "ToolError", "BuildError"),
    "status": ("PointStatus", "RunStatus"),
    "names": ("PLANT", "CONTROLLER", "TRAJECTORY", "FORCE_CHAIN", "PRACTICAL_INSTANCES", "FORCES", "EPSILONS"),
    "atomic": ("open_atomic", "write_text"),
    "signals": ("HANDLED", "Interrupted", "signal_name", "exit_code", "raise_pending", "deferred", "handled"),
    "fmi_metadata": ("base_unit_exponents", "generation_time"),
    "lazy": ("lazy_exports",),
    "outlock": ("FolderBusy", "lock", "release", "owner"),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
