"""The values of one non-Real FMI type of one instance, moved by one FMI call.

Connected and recorded outputs and connected inputs of the types other than Real (Integer,
Boolean, String, Enumeration, FMI 3.0 Float32 and Int8 .. UInt64) cross the FMI boundary in
their own C types, not through the float64 output buffer: one ``TypedValues`` per instance,
type and direction (``slaves.Slave.add_typed_outputs``, ``connect_typed_inputs``).
"""
from __future__ import annotations

from ctypes import c_char_p, c_uint

import numpy as np

__all__ = ["TypedValues"]


class TypedValues:
    """Values of one non-Real type of one instance, moved by one FMI call (fmi2GetInteger,
    fmi3SetUInt8, ...): the outputs it reads or the inputs it sets, in a ctypes array ``values``
    (a numpy view ``np_values`` for the numeric ones). Strings are copied out of the FMU when read
    (``strings``): the FMU owns what its getter returns only until its next call.

    ``sources`` (inputs only): per value, the ``(TypedValues, position)`` of the output it takes.

    Parameters
    ----------
    slave : Slave
        The instance the values belong to.
    kind : str
        Their FMI type (``Variable.type``: ``"Integer"``, ``"Boolean"``, ``"UInt8"``, ...).
    names : list of str
        The variables, in the order of ``values``.
    setting : bool
        True for inputs (the call is the type's setter), False for outputs (its getter).
    """

    def __init__(self, slave, kind: str, names: list[str], setting: bool):
        getter, setter, ctype = slave.api.typed[kind]
        self.kind, self.names, self.n = kind, list(names), len(names)
        self.call = setter if setting else getter
        self.vr = (c_uint * self.n)(*[slave.instance.variables[v].value_reference for v in names])
        self.values = (ctype * self.n)()
        self.string = ctype is c_char_p
        self.strings: list[bytes] = [b""] * self.n
        self.np_values = None if self.string else np.ctypeslib.as_array(self.values)
        self.sources: list[tuple["TypedValues", int]] = []
        self.function = None
        self.args: tuple = ()

    def bind(self, fmu, with_counts: bool) -> None:
        """Fix the FMI function and its arguments once the instance exists.

        Parameters
        ----------
        fmu : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
            The instantiated FMU.
        with_counts : bool
            FMI 3.0: the getters and setters take nValues after the values.
        """
        self.function = getattr(fmu.dll, self.call)
        args = (fmu.component, self.vr, self.n, self.values)
        self.args = args + (self.n,) if with_counts else args

    def read(self) -> int:
        """Get the outputs.

        Returns
        -------
        int
            The FMI status of the call.
        """
        status = self.function(*self.args)
        if self.string:
            self.strings[:] = [b"" if v is None else v for v in self.values]
        return status

    def write(self) -> int:
        """Set the inputs from their sources' latest values.

        Returns
        -------
        int
            The FMI status of the call.
        """
        values = self.values
        for i, (source, j) in enumerate(self.sources):
            values[i] = source.strings[j] if self.string else source.values[j]
        return self.function(*self.args)

    def snapshot(self):
        """A copy of the current values (for a step that may be rejected).

        Returns
        -------
        list of bytes or numpy.ndarray
            The strings, or a copy of the numeric values.
        """
        return list(self.strings) if self.string else self.np_values.copy()

    def restore(self, saved) -> None:
        """Put back values taken by ``snapshot``.

        Parameters
        ----------
        saved : list of bytes or numpy.ndarray
            What ``snapshot`` returned.
        """
        if self.string:
            self.strings[:] = saved
        else:
            self.np_values[:] = saved
