"""What a person looks at: figures, animations, the live view, real-time pacing.

Modules:

``plots/``    the figures of a run and of a sweep (``plot_run``, ``plot_sweep``, ``plot_heatmap``)
``tracks``    a run's trajectory as a ``Track`` for the animations
``animate``   flights as GIF/MP4 (the function ``orchestrator.views.animate.animate``; not
              re-exported here, its name is the module's)
``live``      the live view of a running flight (``open_live_view``)
``realtime``  ``Pacer``: a run paced to the wall clock

Public names (importable from ``orchestrator.views``, each loaded on first use): see ``__all__``.
"""
from __future__ import annotations

from ..core.lazy import lazy_exports

_MODULES = {
    "plots": ("plot_run", "plot_sweep", "plot_heatmap"),
    "tracks": ("Track", "AnimationError", "load_track"),
    "animate": ("Scene", "find_ffmpeg"),
    "live": ("open_live_view",),
    "realtime": ("Pacer",),
}
_HOME = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_HOME)
__getattr__, __dir__ = lazy_exports(__name__, _HOME)
