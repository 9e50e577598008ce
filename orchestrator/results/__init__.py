"""Results of a run: the recorder, the in-memory ``Results`` and the files on disk.

Modules:

``recorder``  ``Recorder`` (the samples on the recording grid, then results.csv/.parquet and
              metrics.json), ``Results`` (a finished or loaded run's columns and metrics), the
              metrics hooks (``register_metrics_hook``)
``store``     the results file formats (CSV, Parquet): ``write_results``, ``read_results``,
              ``results_file``, ``use_format``
``rowstream`` ``RowStream``: the recorded rows appended to results.partial.csv as the flight goes

Public names (importable from ``orchestrator.results``, each loaded on first use): see ``__all__``.
Imports only ``orchestrator.core``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "recorder": ("Results", "Recorder", "MetricsHook", "jsonable", "metrics_hooks", "register_metrics_hook",
                 "add_domain_metrics"),
    "store": ("FORMATS", "check_format", "current_format", "use_format", "results_file", "write_results",
              "read_results", "write_table"),
    "rowstream": ("RowStream",),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
