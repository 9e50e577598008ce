"""What makes two runs the same experiment, for ``sweep --resume``: ``experiment_identity``.

A finished point is taken as it is only when its whole experiment matches: the algorithm and
its settings (step, tolerance and step bounds, corrector iterations, predictor), start and stop
time, output interval, the recorded variables, the parameter values and the FMUs themselves
(the SHA-256 of every instance's archive). ``master.run`` writes it into metrics.json
(``metrics["experiment_identity"]``), the sweep computes it from the system it would run.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

__all__ = ["experiment_identity", "file_digest"]

_DIGESTS: dict[tuple[str, int, int], str] = {}      # (path, size, mtime_ns) -> sha256


def file_digest(path: str | os.PathLike) -> str:
    """The SHA-256 of a file, cached per path, size and modification time.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    str
        The hex digest (``"missing"`` if the file cannot be read).
    """
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return "missing"
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    digest = _DIGESTS.get(key)
    if digest is None:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        digest = _DIGESTS[key] = h.hexdigest()
    return digest


def experiment_identity(system) -> dict[str, Any]:
    """The experiment of ``system`` beyond its parameters (see the module docstring).

    Parameters
    ----------
    system : System
        A validated system.

    Returns
    -------
    dict
        ``algorithm``, ``step_s``, ``tolerance``, ``min_step_s``, ``max_step_s``,
        ``corrector_iterations``, ``predictor``, ``output_interval_s``, ``recorded`` and ``fmus``
        ({instance: sha256 of its archive}); JSON-ready.
    """
    exp = system.experiment
    return {
        "algorithm": getattr(exp, "algorithm", None),
        "step_s": exp.step,
        "tolerance": getattr(exp, "tolerance", None),
        "min_step_s": getattr(exp, "min_step", None),
        "max_step_s": getattr(exp, "max_step", None),
        "corrector_iterations": getattr(exp, "corrector_iterations", None),
        "predictor": getattr(exp, "predictor", None),
        "output_interval_s": getattr(exp, "output_interval", None),
        "recorded": list(system.recorded),
        "fmus": {name: file_digest(inst.fmu) for name, inst in system.instances.items()},
    }
