"""The FMU interface reader: modelDescription.xml -> ``Variable``s, and value conversion.

* ``read_interface(fmu)``: the model description, the variables by name and the outputs'
  direct dependencies on inputs, cached per file;
* ``convert_value(variable, value)``: a scenario value (typed, or text from the command
  line) -> the Python value for the variable's type;
* ``declared_type_name(instance, variable)``: the type as the FMU itself names it.

Above the model layer (``orchestrator.system.model``); below the readers and the loader.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from fmpy import read_model_description

from . import domains
from .model import Instance, Variable

__all__ = ["FMI_VERSIONS", "FMI3_TYPES", "INTEGER_RANGES", "read_interface", "convert_value",
           "declared_type_name"]

#: The modelDescription ``fmiVersion`` values the master runs.
FMI_VERSIONS = ("2.0", "3.0")
#: FMI 3.0 type -> the FMI 2.0 type of the same C type (fmi3Float64 = fmi2Real = double,
#: fmi3Int32 = fmi2Integer = int); Boolean, String and Enumeration keep their names.
FMI3_TYPES = {"Float64": "Real", "Int32": "Integer"}
#: The FMI 3.0 integer types other than Int32, with their ranges.
INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1),
                  "UInt16": (0, 2**16 - 1), "UInt32": (0, 2**32 - 1), "Int64": (-2**63, 2**63 - 1),
                  "UInt64": (0, 2**64 - 1)}

_md_cache: dict[tuple[str, int, int], tuple[Any, dict[str, Variable], dict[str, tuple[str, ...]]]] = {}


def read_interface(fmu: Path):
    """The interface of an FMU file, from its modelDescription.xml.

    Cached per file (path, size, modification time). An output without a ``dependencies``
    attribute depends on every input (FMI 2.0, section 2.2.8; FMI 3.0, section 2.4.8), so an
    FMU that declares nothing is treated as direct feedthrough.

    FMI 3.0 types are given the FMI 2.0 names of the same C types (``FMI3_TYPES``: Float64 ->
    Real, Int32 -> Integer), so that connections, units, parameter values and recording
    validate as for FMI 2.0 and the master knows which getter and setter to call; the other
    FMI 3.0 types keep their names: Float32, Int8 .. UInt64 are connected, recorded and set
    like Real and Integer; Binary and Clock take part in nothing. The independent variable
    ``time`` of an FMI 3.0 FMU has causality "independent" and takes part in nothing.

    Parameters
    ----------
    fmu : pathlib.Path
        The FMU file.

    Returns
    -------
    tuple
        ``(model_description, variables, dependencies)``: the fmpy ``ModelDescription``, the
        ``Variable``s by name, and output -> the inputs it depends on directly.

    Raises
    ------
    Exception
        Whatever fmpy raises for an unreadable archive or an invalid modelDescription.xml.
    """
    stat = fmu.stat()
    key = (str(fmu.resolve()), stat.st_size, stat.st_mtime_ns)
    if key in _md_cache:
        return _md_cache[key]
    md = read_model_description(str(fmu))
    variables = {}
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        kind = FMI3_TYPES.get(v.type, v.type) if md.fmiVersion.startswith("3.") else v.type
        declared = getattr(v.declaredType, "name", None) if v.declaredType is not None else None
        variables[v.name] = Variable(v.name, v.valueReference, kind, v.causality, v.variability,
                                     unit, v.start, v.description, *domains.bounds_of(v), declared_type=declared)
    inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
    dependencies = {}
    declared = {u.variable.name: u for u in md.outputs}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        unknown = declared.get(v.name)
        if unknown is None or unknown.dependencies is None:
            dependencies[v.name] = inputs
        else:
            dependencies[v.name] = tuple(d.name for d in unknown.dependencies if d.causality == "input")
    _md_cache[key] = (md, variables, dependencies)
    return _md_cache[key]


def declared_type_name(inst: Instance, var: Variable) -> str:
    """The type of a variable as its FMU declares it.

    Parameters
    ----------
    inst : Instance
        The instance the variable belongs to.
    var : Variable
        The variable.

    Returns
    -------
    str
        ``var.type``, except that FMI 3.0 Real and Integer (read from Float64 and Int32) are
        given back their FMI 3.0 names.
    """
    if inst.model_description.fmiVersion.startswith("3."):
        return {fmi2: fmi3 for fmi3, fmi2 in FMI3_TYPES.items()}.get(var.type, var.type)
    return var.type


def convert_value(variable: Variable, value: Any, text: bool = True) -> Any:
    """A scenario value (TOML value or ``--set`` text) -> the Python value for the variable's type.

    Range checks are ``domains.check_value``'s, not done here.

    Parameters
    ----------
    variable : Variable
        The variable the value is for.
    value : Any
        The value as written.
    text : bool, default True
        True: a string is parsed by the variable's type (``--set``, ``--grid``: text is all a
        command line has); False: a string is refused for every type but String (a scenario
        file says ``eps1 = 0.4``; ``eps1 = "0.4"`` is refused, like ``stop_time = "300"``).

    Returns
    -------
    float, int, bool or str
        The converted value.

    Raises
    ------
    ValueError
        With a user-facing message (``"expects a Real number, got ..."``).
    """
    kind = variable.type
    if kind == "Float32":
        kind = "Real"
    elif kind in INTEGER_RANGES:
        low, high = INTEGER_RANGES[kind]
        value = convert_value(Variable(variable.name, 0, "Integer", "", "", None, None, None), value, text)
        if not low <= value <= high:
            raise ValueError(f"expects {'an' if kind.startswith('I') else 'a'} {kind} in [{low}, {high}], got {value}")
        return value
    if kind not in ("Real", "Integer", "Enumeration", "Boolean", "String"):
        raise ValueError(f"has type {kind}, which cannot be set from a scenario")
    if isinstance(value, str) and not text and kind != "String":
        article = "an" if kind[0] in "IE" else "a"
        raise ValueError(f"expects {article} {kind}{' number' if kind == 'Real' else ''}, got the string "
                         f"{value!r} (write the value without quotes)")
    if isinstance(value, str):
        return _parse_text(kind, value)
    if kind == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"expects a Real number, got {value!r}")
        return float(value)
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"expects an Integer, got {value!r}")
        return value
    if kind == "Boolean":
        if not isinstance(value, bool):
            raise ValueError(f"expects a Boolean, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ValueError(f"expects a String, got {value!r}")
    return value


def _parse_text(kind: str, value: str) -> Any:
    """A value given as text, parsed by ``kind`` (Real, Integer, Enumeration, Boolean, String)."""
    text = value.strip()
    if kind == "Real":
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"expects a Real number, got {value!r}") from None
    if kind in ("Integer", "Enumeration"):
        try:
            return int(text)
        except ValueError:
            raise ValueError(f"expects an Integer, got {value!r}") from None
    if kind == "Boolean":
        lowered = text.lower()
        if lowered in ("true", "1", "yes", "on"):
            return True
        if lowered in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"expects a Boolean (true/false), got {value!r}")
    return value
