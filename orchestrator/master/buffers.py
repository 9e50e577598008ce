"""The system-wide output buffer of a run and the instances wired to it.

One float64 slot per Real output of every instance, in the system's order; per instance the
outputs that feed an input first (``Slave.n_connected``, read after each step), then those only
recorded (``Slave.n_recorded``, read at the recording instants), then the rest (read at
initialization only). Each ``Slave`` reads its outputs straight into its slice of the buffer
and takes its Real inputs from their sources' slots. Outputs of the other FMI types (Integer,
Boolean, String, Enumeration, FMI 3.0 Float32 and Int8 .. UInt64) that are connected or
recorded move in their own C types (``fmi.slaves.TypedValues``, one per instance and type); the
recorded ones are copied into float64 slots after the Real outputs at the recording instants
(``typed_records``).
"""
from __future__ import annotations

from ctypes import c_double
from dataclasses import dataclass

import numpy as np

from ..fmi.slaves import Slave

__all__ = ["OutputBuffer", "build_buffer"]


@dataclass
class OutputBuffer:
    """The output buffer of a system and its instances (``build_buffer``).

    Parameters
    ----------
    y : ctypes array of c_double
        The buffer.
    y_np : numpy.ndarray
        A numpy view of ``y``.
    units : dict of str to Slave
        The instances, by name, wired to ``y``.
    index : dict
        ``{(instance, output): slot in y}`` of every Real and recorded output.
    typed_records : list of tuple
        Per group of recorded non-Real outputs read by one call: ``(TypedValues, positions in
        it, slots in y)``.
    """

    y: object
    y_np: np.ndarray
    units: dict
    index: dict
    typed_records: list


def build_buffer(system) -> OutputBuffer:
    """Lay out the output buffer of ``system`` and create its instances' ``Slave`` objects.

    Parameters
    ----------
    system : System
        A validated system.

    Returns
    -------
    OutputBuffer
        The buffer, the instances (not yet loaded) and where each output is.
    """
    names = list(system.instances)
    connected = {(c.source, c.source_variable) for c in system.connections}
    recorded = {tuple(c.split(".", 1)) for c in system.recorded}
    n_total = sum(len(system.instances[n].real_outputs) for n in names)
    # non-Real outputs that are recorded get a float64 slot after the Real ones (a copy, made at
    # recording instants); the values that cross connections stay in their own C types
    typed_recorded = [(n, o) for n, o in (tuple(c.split(".", 1)) for c in system.recorded)
                      if system.instances[n].variables[o].type != "Real"]
    y = (c_double * max(1, n_total + len(typed_recorded)))()
    y_np = np.frombuffer(y, dtype=np.float64)
    units: dict[str, Slave] = {}
    index: dict[tuple[str, str], int] = {}
    offset = 0
    for n in names:
        inst = system.instances[n]
        outs = inst.real_outputs
        conn = [o for o in outs if (n, o) in connected]
        rec = [o for o in outs if (n, o) not in connected and (n, o) in recorded]
        rest = [o for o in outs if (n, o) not in connected and (n, o) not in recorded]
        unit = Slave(n, inst, y, offset, conn + rec + rest, len(conn), len(rec),
                      getattr(inst, "multiplier", 1))
        for j, o in enumerate(unit.output_names):
            index[(n, o)] = offset + j
        offset += unit.n_out
        units[n] = unit
    typed = _typed_connections(system, units, connected, recorded)
    for n, unit in units.items():
        conns = [c for c in system.connections if c.target == n and c not in typed]
        unit.connect_inputs([c.target_variable for c in conns],
                             [index[(c.source, c.source_variable)] for c in conns])
    records: list = []    # (TypedValues, positions in it, slots in y) per recorded type group
    for j, (n, o) in enumerate(typed_recorded):
        index[(n, o)] = n_total + j
        port, position = typed[(n, o)]
        if not records or records[-1][0] is not port:
            records.append((port, [], []))
        records[-1][1].append(position)
        records[-1][2].append(n_total + j)
    records = [(port, np.array(pos, dtype=np.intp), np.array(slots, dtype=np.intp))
               for port, pos, slots in records]
    return OutputBuffer(y, y_np, units, index, records)


def _typed_connections(system, units: dict, connected: set, recorded: set) -> dict:
    """Set up the non-Real outputs that are connected or recorded (``fmi.slaves.TypedValues``, one per
    instance and type) and the non-Real inputs with their sources.

    Returns {(instance, output): (TypedValues, position)} plus {connection: None} for the
    typed connections.
    """
    where: dict = {}
    for n, unit in units.items():
        by_type: dict[str, list[str]] = {}
        for o in system.instances[n].outputs:
            kind = system.instances[n].variables[o].type
            if kind != "Real" and ((n, o) in connected or (n, o) in recorded):
                by_type.setdefault(kind, []).append(o)
        feeds = any((n, o) in connected for names in by_type.values() for o in names)
        for o, port in unit.add_typed_outputs(by_type, feeds).items():
            where[(n, o)] = port
    for n, unit in units.items():
        by_type: dict[str, list] = {}
        for c in system.connections:
            if c.target == n and (c.source, c.source_variable) in where:
                kind = system.instances[n].variables[c.target_variable].type
                by_type.setdefault(kind, []).append(c)
                where[c] = None
        for kind, conns in by_type.items():
            unit.connect_typed_inputs(kind, [c.target_variable for c in conns],
                                       [where[(c.source, c.source_variable)] for c in conns])
    return where

