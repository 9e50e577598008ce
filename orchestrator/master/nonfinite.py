"""No silent NaN: a NaN or an infinity in an output stops the run, naming the output and the time.

The check (the same in every stepping loop, for every algorithm and the step-size control):

* **what**: every slot of the system-wide output buffer ``y`` (``orchestrator.buffers``): every
  Real output the master reads (the connected ones after every step, the recorded ones at the
  recording instants, all of them at initialization) and the recorded non-Real ones;
* **when**: at every communication point, after the propagation and the reading of the recorded
  outputs, before the row is recorded (so no recorded row holds a non-finite value), and at the
  row of an FMU-requested end;
* **how**: ``math.isfinite(y.dot(zeros))`` (NaN * 0 and inf * 0 are NaN, a finite value * 0 is
  0), about 2 us per check;
* **what then**: :class:`NonFiniteOutput`, a ``SimulationError`` with ``status`` ``"non-finite"``,
  ``call`` the getter (``fmi2GetReal`` / ``fmi3GetFloat64``), ``variable`` and ``value``; the run
  ends with status ``failed`` like any FMU failure, the rows up to the last finite one kept. Its
  message: ``"a.y is NaN at t = 0.4 s (a non-finite output)"``.

Where the value reaches another FMU first and that FMU fails on it (it refuses the input, or its
doStep errs), the failure is named after the producer, not the consumer:
``"a.y is NaN (its output after t = 0.3 s), and b failed on it: b: fmi2DoStep returned ..."``
(:func:`producer_of`: of the instances with a non-finite output, the first, in the schedule's
step order, whose own inputs are finite).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..core.errors import SimulationError

# the check's own NaN * 0 (it is what finds the value, then reported as NonFiniteOutput)
warnings.filterwarnings("ignore", "invalid value encountered in dot", RuntimeWarning, __name__)
# the step-size control's error estimate of that step (inf - inf), before the check runs
warnings.filterwarnings("ignore", "invalid value encountered in subtract", RuntimeWarning, r"orchestrator\.")

__all__ = ["NonFiniteOutput", "FiniteCheck", "describe_value", "producer_of"]


def describe_value(value: float) -> str:
    """``"NaN"``, ``"+inf"`` or ``"-inf"`` (or the value, if finite).

    Parameters
    ----------
    value : float
        The value.

    Returns
    -------
    str
        Its name.
    """
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "+inf" if value > 0 else "-inf"
    return repr(float(value))


class NonFiniteOutput(SimulationError):
    """An output of an FMU is NaN or infinite (see the module docstring).

    Parameters
    ----------
    instance : str
        The producing instance.
    variable : str
        Its output.
    value : float
        The value (NaN, +inf or -inf).
    time : float or None
        The communication point, s.
    call : str
        The getter that read it (``fmi2GetReal``, ``fmi3GetFloat64``).
    consumer : SimulationError, optional
        The failure of the instance the value reached first, when that is what stopped the run.

    Attributes
    ----------
    variable, value, consumer
        As given.
    """

    def __init__(self, instance: str, variable: str, value: float, time: float | None, call: str,
                 consumer: SimulationError | None = None):
        super().__init__(instance, call, time, "non-finite", "", condition=f"{variable} is {describe_value(value)}")
        self.variable, self.value, self.consumer = variable, float(value), consumer
        what = f"{instance}.{variable} is {describe_value(value)}"
        if consumer is None:
            when = f" at t = {time:.6g} s" if time is not None else " at initialization"
            text = f"{what}{when} (a non-finite output)"
        else:
            when = f" (its output after t = {time:.6g} s)" if time is not None else ""
            text = f"{what}{when}, and {consumer.instance} failed on it: {consumer}"
        self.args = (text,)

    def __str__(self) -> str:
        return self.args[0]


class FiniteCheck:
    """The check of one run's output buffer (see the module docstring).

    Parameters
    ----------
    y : numpy.ndarray
        The output buffer.
    index : dict
        ``{(instance, output): slot}`` of the buffer.
    units : dict of str to Slave
        The instances (for their getter names and inputs).
    order : list of str
        The step order (the first producer in it is named).
    """

    def __init__(self, y: np.ndarray, index: dict, units: dict, order: list[str]):
        self.y = y
        self.zeros = np.zeros_like(y)
        self.units = units
        self.order = list(order) + [n for n in units if n not in order]
        self.names = [("", "")] * len(y)
        for key, slot in index.items():
            self.names[slot] = key

    def ok(self) -> bool:
        """True if every slot of the buffer is finite.

        Returns
        -------
        bool
            ``math.isfinite(y.dot(zeros))``.
        """
        return math.isfinite(self.y.dot(self.zeros))

    def __call__(self, t: float | None) -> None:
        """Raise :class:`NonFiniteOutput` if a slot is not finite.

        Parameters
        ----------
        t : float or None
            The communication point, s.

        Raises
        ------
        NonFiniteOutput
            Naming the producer (``producer_of``), its output and value.
        """
        if not math.isfinite(self.y.dot(self.zeros)):
            raise self.error(t)

    def error(self, t: float | None, consumer: SimulationError | None = None) -> NonFiniteOutput | None:
        """The :class:`NonFiniteOutput` of the buffer now, None if every slot is finite.

        Parameters
        ----------
        t : float or None
            The communication point, s.
        consumer : SimulationError, optional
            The failure the value caused in the instance it reached.

        Returns
        -------
        NonFiniteOutput or None
            The error.
        """
        found = producer_of(self.y, self.names, self.units, self.order)
        if found is None:
            return None
        instance, variable, value = found
        if consumer is not None and consumer.instance == instance:
            return None               # the failing instance's own output: its own failure says it
        unit = self.units.get(instance)
        call = unit.api.get_real if unit is not None else "get"
        return NonFiniteOutput(instance, variable, value, t, call, consumer)


def producer_of(y: np.ndarray, names: list, units: dict, order: list[str]) -> tuple[str, str, float] | None:
    """The non-finite output to blame: (instance, output, value), None if ``y`` is finite.

    Of the instances with a non-finite slot, the first in ``order`` whose own inputs (the values
    last set) are finite; if none is, the first in ``order``.

    Parameters
    ----------
    y : numpy.ndarray
        The output buffer.
    names : list of tuple
        ``(instance, output)`` of every slot.
    units : dict of str to Slave
        The instances (``in_np``: their Real inputs as last set).
    order : list of str
        The instances in step order.

    Returns
    -------
    tuple or None
        The instance, its output and the value.
    """
    bad = np.flatnonzero(~np.isfinite(y))
    if not len(bad):
        return None
    first: dict[str, int] = {}
    for slot in bad.tolist():
        first.setdefault(names[slot][0], slot)
    candidates = [n for n in order if n in first]
    for name in candidates:
        inputs = getattr(units.get(name), "in_np", None)
        if inputs is None or np.isfinite(inputs).all():
            slot = first[name]
            return name, names[slot][1], float(y[slot])
    slot = first[candidates[0]] if candidates else int(bad[0])
    return names[slot][0], names[slot][1], float(y[slot])
