"""What ``master.run`` leaves when a signal finds it stuck in an FMU call (``core.signals.last_words``)."""
from __future__ import annotations

import shutil
import signal
import time as _time

from ..core import signals
from ..core.status import RunStatus
from ..results.recorder import add_domain_metrics

__all__ = ["stuck_words"]


def stuck_words(master, system, out_dir, wall0: float):
    """The last words of ``run`` for ``signals.last_words``: a signal the main thread cannot take
    (stuck in an FMU call) writes the rows so far as interrupted, without calling the FMUs.

    Parameters
    ----------
    master : Master
        The run's master (its recorder, units and stream).
    system : System
        The system (for the domain metrics).
    out_dir : str or pathlib.Path or None
        Where the run writes.
    wall0 : float
        ``time.perf_counter()`` at the start of the run.

    Returns
    -------
    callable
        ``last_words(signum) -> str``.
    """

    def last_words(signum: int) -> str:
        name = signal.Signals(signum).name
        partial = master.results(RunStatus.INTERRUPTED, f"interrupted by {name}")
        partial.metrics.update(signal=name, wall_time_s=_time.perf_counter() - wall0,
                               stuck_call=f"an FMU call did not return within {signals.HANG_GRACE_S:g} s")
        add_domain_metrics(partial, system)
        for unit in master.units.values():       # never call a stuck FMU: only remove its folder
            if unit.unzipdir is not None:
                shutil.rmtree(unit.unzipdir, ignore_errors=True)
        if out_dir is None:
            return f"{len(partial)} rows recorded up to t = {partial.time[-1]:g} s are lost (no output folder)" \
                if len(partial) else ""
        partial.write(out_dir)
        master.stream.close()
        return f"results so far ({len(partial)} rows) written to {out_dir}/"
    return last_words
