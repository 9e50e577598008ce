"""Parameter domains: every value a scenario sets, checked before any FMU is instantiated.

Three sources, checked in this order for every parameter and input start value an instance
is given (``System`` validation, ``system.load_system``):

- the variable's type range: a Real must be finite (NaN and infinities are refused; FMI
  cannot declare that, and a non-finite parameter would only surface as ``null`` in
  metrics.json), an FMI 2.0 Integer / FMI 3.0 Int32 must fit a C int (the value would
  otherwise be wrapped modulo 2^32 on its way into the FMU);
- the FMI ``min`` / ``max`` attributes of the modelDescription (of the variable, else of its
  declared type), for any FMU, the project's and foreign ones alike;
- for the project's own FMUs (``generationTool`` "quadrotor-fmi ..."), the relations between
  parameters declared next to the parameter tables (``quadmodel.parameters.RELATIONS``,
  e.g. ``f_min <= f_max``), on the values the instance will start with (set or default).

Every violation is one message naming the parameter, its value and the valid range; the
caller attaches instance and file (``system.Problem``).
"""
from __future__ import annotations

import importlib
import math
from typing import Any, Iterator

INT32_MIN, INT32_MAX = -2**31, 2**31 - 1
INT64_MIN, INT64_MAX = -2**63, 2**63 - 1
_TINY = math.nextafter(0.0, 1.0)       # the FMI min of a strict "> 0" bound (quadmodel.parameters.fmi_bounds)
PROJECT_TOOL = "quadrotor-fmi"


def _bound(text: Any) -> float | None:
    """An FMI min/max attribute (text, as fmpy gives it) -> a number, or None if absent or unreadable."""
    if text is None:
        return None
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value if not math.isnan(value) else None


def bounds_of(model_variable) -> tuple[float | None, float | None]:
    """The FMI ``min`` / ``max`` of a variable: its own attributes, else its declared type's.

    Parameters
    ----------
    model_variable : fmpy.model_description.ScalarVariable
        The variable, as fmpy reads it (``min``/``max`` as text, ``declaredType``).

    Returns
    -------
    min, max : float or None
        The bounds; None where absent or unreadable (NaN counts as absent).
    """
    low, high = _bound(getattr(model_variable, "min", None)), _bound(getattr(model_variable, "max", None))
    declared = getattr(model_variable, "declaredType", None)
    if declared is not None:
        if low is None:
            low = _bound(getattr(declared, "min", None))
        if high is None:
            high = _bound(getattr(declared, "max", None))
    return low, high


def _number(value: float) -> str:
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{value:.10g}"


def range_text(low: float | None, high: float | None) -> str:
    """A valid range in words, for messages.

    Parameters
    ----------
    low, high : float or None
        The bounds (None: unbounded). The smallest positive double as ``low`` (or its negative as
        ``high``) is a strict bound, ``> 0`` (``< 0``).

    Returns
    -------
    str
        ``(5e-324, None)`` -> ``"> 0"``; ``(0, 3)`` -> ``"in [0, 3]"``; ``(None, 2)`` ->
        ``"<= 2"``; ``(None, None)`` -> ``""``.
    """
    if low is not None and low == _TINY:
        lower = "> 0"
    elif low is not None:
        lower = f">= {_number(low)}"
    else:
        lower = None
    if high is not None and high == -_TINY:
        upper = "< 0"
    elif high is not None:
        upper = f"<= {_number(high)}"
    else:
        upper = None
    if lower and upper:
        if lower.startswith(">=") and upper.startswith("<="):
            return f"in [{_number(low)}, {_number(high)}]"
        return f"{lower} and {upper}"
    return lower or upper or ""


def _type_range(kind: str, fmi_version: str) -> tuple[int, int] | None:
    if kind == "Integer":
        return INT32_MIN, INT32_MAX
    if kind == "Enumeration":
        return (INT64_MIN, INT64_MAX) if fmi_version.startswith("3.") else (INT32_MIN, INT32_MAX)
    return None


def check_value(variable, value: Any, fmi_version: str = "2.0") -> str | None:
    """The problem with setting ``variable`` to ``value``, or None.

    Checked: a Real must be finite; an Integer (and an Enumeration: 32-bit in FMI 2.0, 64-bit in
    FMI 3.0) must fit its C type; a Real, Integer or Enumeration must lie within the variable's
    FMI ``min`` / ``max``.

    Parameters
    ----------
    variable : orchestrator.system.Variable
        The variable (its name, FMI type, ``min``, ``max`` and unit).
    value : object
        The value, already converted to the variable's type.
    fmi_version : str, optional
        The FMU's FMI version (default ``"2.0"``); it sizes the Enumeration type.

    Returns
    -------
    str or None
        One message naming the variable, the value and the valid range; None if the value is valid.
    """
    kind = variable.type
    if kind == "Real":
        if not math.isfinite(value):
            return f"{variable.name} = {value!r}: must be a finite number"
    type_range = _type_range(kind, fmi_version)
    if type_range is not None and not type_range[0] <= value <= type_range[1]:
        width = "64" if type_range[1] == INT64_MAX else "32"
        return (f"{variable.name} = {value!r} does not fit the FMU's {width}-bit {kind} "
                f"(range [{type_range[0]}, {type_range[1]}])")
    if kind not in ("Real", "Integer", "Enumeration"):
        return None
    low, high = variable.min, variable.max
    if (low is not None and value < low) or (high is not None and value > high):
        unit = f" {variable.unit}" if variable.unit else ""
        hint = ""
        if variable.unit == "rad" and kind == "Real" and abs(value) > 1.0:
            hint = f"; the value is in radians ({value:g} degrees is {math.radians(value):.6g} rad)"
        return (f"{variable.name} = {value!r}{unit} is out of range: must be {range_text(low, high)}"
                f" (modelDescription min/max){hint}")
    return None


def _parameters_module():
    """``quadmodel.parameters`` (installed with the package, editable or not), or None without it."""
    try:
        return importlib.import_module("quadmodel.parameters")
    except ModuleNotFoundError as exc:
        if exc.name not in ("quadmodel", "quadmodel.parameters"):
            raise
        return None


def is_project_fmu(model_description) -> bool:
    """True for an FMU built by this project's build_fmus.py (its ``generationTool`` starts with ``PROJECT_TOOL``).

    Parameters
    ----------
    model_description : fmpy.model_description.ModelDescription
        The FMU's model description.

    Returns
    -------
    bool
    """
    return (getattr(model_description, "generationTool", None) or "").startswith(PROJECT_TOOL)


def relation_problems(instance) -> Iterator[tuple[str, str]]:
    """The relations between parameters that the start values of ``instance`` break.

    The relations are ``quadmodel.parameters.RELATIONS`` of the instance's block (e.g. ``f_min <=
    f_max``), checked on the values it starts with (set in the scenario, else the FMU default).
    Only the project's own FMUs are checked; a relation with a value that is not a number is
    skipped.

    Parameters
    ----------
    instance : orchestrator.system.Instance
        The instance (its model description, variables and set parameters).

    Yields
    ------
    variable : str
        The parameter to blame: the left one if the scenario set it, else the right one.
    message : str
        The relation and the two values.
    """
    md = instance.model_description
    if not is_project_fmu(md):
        return
    parameters = _parameters_module()
    if parameters is None:
        return
    relations = parameters.RELATIONS.get(md.coSimulation.modelIdentifier, ())
    for left, operator, right in relations:
        if left not in instance.variables or right not in instance.variables:
            continue
        values = []
        for name in (left, right):
            value = instance.parameters.get(name, instance.variables[name].start)
            try:
                values.append(float(value))
            except (TypeError, ValueError):
                break
        else:
            if not parameters.relation_holds(values[0], operator, values[1]):
                culprit = left if left in instance.parameters else right
                yield culprit, (f"{left} = {values[0]!r} and {right} = {values[1]!r} break the relation "
                                f"{left} {operator} {right}")
