"""Profiling of a run (``master.run(..., profile=True)``, ``metrics["profile"]``).

``ProfiledCoupling`` is a ``Coupling`` whose ops time their FMI calls per instance (set, doStep,
get); ``profile_summary`` turns the timers into the metrics: per instance ``set_s``,
``do_step_s``, ``get_s`` and ``calls``, and the master's own share of the stepping wall time.
"""
from __future__ import annotations

import time as _time

from .coupling import Coupling

__all__ = ["ProfiledCoupling", "profile_summary"]


def _timed(function, cell: list, index: int):
    """``function`` wrapped to add its wall time to ``cell[index]`` (the wrapper's own cost included)."""
    clock = _time.perf_counter

    def timed(*args):
        t = clock()
        status = function(*args)
        cell[index] += clock() - t
        cell[3] += 1
        return status
    return timed


class ProfiledCoupling(Coupling):
    """A Coupling whose ops time their FMI calls per instance.

    Parameters
    ----------
    coupling : Coupling
        The coupling to time (its instances, buffer, checks and schedule are taken over).

    Attributes
    ----------
    cells : dict of str to list
        Per instance ``[set_s, do_step_s, get_s, calls]``.
    """

    def __init__(self, coupling: Coupling):
        super().__init__(coupling.units, coupling.y, coupling.check, coupling.check_step,
                         coupling.schedule, coupling.t0, coupling.read_all_outputs)
        self.cells = {name: [0.0, 0.0, 0.0, 0] for name in coupling.units}
        self._ops_of: dict = {}

    def ops(self, names) -> list:
        """The ops of ``Coupling.ops``, with timed setReal, doStep and getReal functions.

        Parameters
        ----------
        names : iterable of str
            The instances, in the order wanted.

        Returns
        -------
        list of tuple
            One op per instance (see ``Coupling``).
        """
        ops = []
        for op in super().ops(names):
            name = op.unit.name
            if name not in self._ops_of:
                cell = self.cells[name]
                self._ops_of[name] = (_timed(op.set_real, cell, 0), _timed(op.do_step, cell, 1),
                                      _timed(op.get_real, cell, 2))
            set_real, do_step, get_real = self._ops_of[name]
            ops.append(op._replace(set_real=set_real, get_real=get_real, do_step=do_step))
        return ops


def profile_summary(coupling: Coupling, total: float) -> dict:
    """``metrics["profile"]`` from the timers of ``coupling``.

    Parameters
    ----------
    coupling : Coupling
        The run's coupling (a ``ProfiledCoupling``; any other gives no instances).
    total : float
        The stepping wall time, s.

    Returns
    -------
    dict
        ``instances`` ({name: {set_s, do_step_s, get_s, calls}}), ``master_s`` (the rest of
        ``total``), ``total_s`` and a ``note`` on what is counted where.
    """
    cells = getattr(coupling, "cells", {})
    instances = {name: {"set_s": c[0], "do_step_s": c[1], "get_s": c[2], "calls": c[3]} for name, c in cells.items()}
    inside = sum(c[0] + c[1] + c[2] for c in cells.values())
    return {"instances": instances, "master_s": max(0.0, total - inside), "total_s": total,
            "note": "FMI calls of the stepping loop (FMU state calls of the predictor-corrector and the reads "
                    "of recorded-only outputs count to the master); each call's timer is in its instance's share"}
