"""The checks of an assembled system: values, connections, sweeps, loops, unconnected inputs.

Each check takes the instances read so far and a ``problem`` callback, and reports every
problem it finds through it (it never stops at the first), so that ``load_system`` reports
all of them at once. A check skips what refers to an instance whose FMU could not be read
(that is reported once, where the FMU is read).

The ``problem`` callbacks: ``problem(message, instance=None, variable=None)`` (the loader
adds the file) collects one ``Problem``.

Above the model, interface and graph layers; below the loader.
"""
from __future__ import annotations

import difflib
from typing import Any, Callable, Iterable, Mapping

from . import domains
from .graph import describe_loop, find_algebraic_loops
from .interface import convert_value, declared_type_name
from .model import CONNECTABLE_TYPES, NAME_RE, Connection, Instance

__all__ = ["suggest", "unknown_variable", "parameter_value", "set_parameter", "check_domains",
           "check_connections", "check_sweep", "check_sweep_cases",
           "check_algebraic_loops", "unconnected_input_warnings"]

#: The type of the ``problem`` callbacks.
ProblemCallback = Callable[..., None]


def suggest(name: str, candidates: Iterable[str]) -> str:
    """The hint after an unknown instance name.

    Parameters
    ----------
    name : str
        The name as written.
    candidates : iterable of str
        The names it may have meant.

    Returns
    -------
    str
        ``" (did you mean 'x'?)"`` for the closest candidate, else ``" (instances: ...)"``
        listing them, else ``""``.
    """
    candidates = list(candidates)
    hint = difflib.get_close_matches(name, candidates, n=1)
    if hint:
        return f" (did you mean '{hint[0]}'?)"
    return f" (instances: {', '.join(candidates)})" if candidates else ""


def unknown_variable(inst: Instance, name: str) -> str:
    """The message for a variable an FMU does not have.

    Parameters
    ----------
    inst : Instance
        The instance it was looked for in.
    name : str
        The variable's name as written.

    Returns
    -------
    str
        ``"unknown variable (X.fmu has no 'name'; did you mean 'y'?)"``.
    """
    hint = difflib.get_close_matches(name, list(inst.variables), n=1)
    return f"unknown variable ({inst.fmu.name} has no '{name}'" + (f"; did you mean '{hint[0]}'?)" if hint else ")")


def parameter_value(inst: Instance, name: str, value: Any, text: bool = True) -> tuple[Any, str | None]:
    """A value for a parameter, converted, or what is wrong with it.

    Parameters
    ----------
    inst : Instance
        The instance.
    name : str
        The parameter's name.
    value : Any
        The value as written.
    text : bool, default True
        Whether a string is text to parse (see ``convert_value``).

    Returns
    -------
    tuple
        ``(converted value, None)``, or ``(None, message)`` if ``name`` is not a settable
        parameter or the value does not fit its type.
    """
    var = inst.variables.get(name)
    if var is None:
        return None, unknown_variable(inst, name)
    if var.causality != "parameter":
        hint = " (input start values go in [instance.start])" if var.causality == "input" else ""
        return None, f"not a parameter: '{name}' has causality {var.causality}{hint}"
    if var.variability == "constant":
        return None, f"parameter '{name}' is a constant and cannot be set"
    try:
        return convert_value(var, value, text), None
    except ValueError as exc:
        return None, f"parameter {exc}"


def set_parameter(inst: Instance, name: str, value: Any, problem: Callable[[str], None], text: bool = True) -> bool:
    """Set a parameter of an instance, or report why not.

    Parameters
    ----------
    inst : Instance
        The instance (its ``parameters`` get the converted value).
    name : str
        The parameter's name.
    value : Any
        The value as written.
    problem : callable
        ``problem(message)``, called when the value is refused.
    text : bool, default True
        Whether a string is text to parse (see ``convert_value``).

    Returns
    -------
    bool
        True if it was set.
    """
    converted, message = parameter_value(inst, name, value, text)
    if message is None:
        inst.parameters[name] = converted
        return True
    problem(message)
    return False


def check_domains(inst: Instance, origins: Mapping[str, tuple], problem: ProblemCallback) -> None:
    """Check every parameter and start value of an instance against its domain.

    The type's range and the FMI min/max, and the relations of the project's blocks
    (``orchestrator.system.domains``).

    Parameters
    ----------
    inst : Instance
        The instance, its values set.
    origins : mapping of str to tuple
        Variable -> ``(file, override label)`` it was set from (for the messages).
    problem : callable
        ``problem(message, instance, variable, file)``.
    """
    version = inst.model_description.fmiVersion
    for what, values in (("parameter", inst.parameters), ("start value", inst.start_values)):
        for name, value in values.items():
            message = domains.check_value(inst.variables[name], value, version)
            if message is not None:
                file, label = origins.get(name, (None, None))
                problem(f"{what} {message}" + (f" [{label}]" if label else ""), inst.name, name, file)
    for name, message in domains.relation_problems(inst):
        file, label = origins.get(name, (None, None))
        problem(f"parameters {message}" + (f" [{label}]" if label else ""), inst.name, name, file)


def check_connections(instances: Mapping[str, Instance], known_names: set[str], connections: Iterable[Connection],
                      problem: ProblemCallback) -> list[Connection]:
    """Check every connection: its ends exist, go output -> input, and agree in type and unit.

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances read.
    known_names : set of str
        Every instance the scenario declares (those whose FMU could not be read included:
        their connections are skipped, the FMU is reported already).
    connections : iterable of Connection
        The connections.
    problem : callable
        ``problem(message, instance, variable)``.

    Returns
    -------
    list of Connection
        The connections between instances read whose ends exist with the right causalities
        (those the loop check can follow), in order.
    """
    sources_of: dict[tuple[str, str], list[Connection]] = {}
    usable = []
    for c in connections:
        ok = True
        for inst_name, var_name, role, wanted in ((c.source, c.source_variable, "source", "output"),
                                                  (c.target, c.target_variable, "target", "input")):
            if inst_name not in known_names:
                problem(f"connection '{c}': unknown {role} instance{suggest(inst_name, known_names)}",
                        inst_name, var_name)
                ok = False
                continue
            if inst_name not in instances:      # its FMU is already reported
                ok = False
                continue
            var = instances[inst_name].variables.get(var_name)
            if var is None:
                problem(f"connection '{c}': {unknown_variable(instances[inst_name], var_name)}", inst_name, var_name)
                ok = False
            elif var.causality != wanted:
                problem(f"connection '{c}': the {role} must be an {wanted}, but '{var_name}' is a {var.causality}",
                        inst_name, var_name)
                ok = False
        if not ok:
            continue
        usable.append(c)
        src = instances[c.source].variables[c.source_variable]
        dst = instances[c.target].variables[c.target_variable]
        if src.type != dst.type:
            problem(f"connection '{c}': type mismatch, {declared_type_name(instances[c.source], src)} -> "
                    f"{declared_type_name(instances[c.target], dst)}", c.target, c.target_variable)
        elif src.type not in CONNECTABLE_TYPES:
            problem(f"connection '{c}': {src.type} variables cannot be connected (supported: "
                    f"{', '.join(CONNECTABLE_TYPES)})", c.target, c.target_variable)
        elif src.type == "Enumeration" and src.declared_type != dst.declared_type:
            problem(f"connection '{c}': enumeration type mismatch, {src.declared_type} -> {dst.declared_type}",
                    c.target, c.target_variable)
        elif src.unit is not None and dst.unit is not None and src.unit != dst.unit:
            problem(f"connection '{c}': unit mismatch, {c.source}.{c.source_variable} is in '{src.unit}'"
                    f" but {c.target}.{c.target_variable} expects '{dst.unit}'", c.target, c.target_variable)
        sources_of.setdefault((c.target, c.target_variable), []).append(c)
    for (inst_name, var_name), conns in sources_of.items():
        if len(conns) > 1:
            froms = ", ".join(f"{c.source}.{c.source_variable}" for c in conns)
            problem(f"input connected {len(conns)} times (from {froms}); an input takes exactly one source",
                    inst_name, var_name)
    return usable


def check_sweep(grid: Any, instances: Mapping[str, Instance], known_names: set[str],
                problem: ProblemCallback) -> dict[str, list]:
    """Check a ``[sweep]`` grid: every key names a parameter, every value fits it.

    Parameters
    ----------
    grid : Any
        The ``grid`` as written, ``{"instance.parameter": [values, ...]}`` (None: no grid).
    instances : mapping of str to Instance
        The instances read.
    known_names : set of str
        Every instance the scenario declares.
    problem : callable
        ``problem(message, instance=None, variable=None)``.

    Returns
    -------
    dict of str to list
        The grid's entries that name a known instance, values as written.
    """
    if grid is None:
        return {}
    if not isinstance(grid, dict):
        problem("[sweep] grid must be a table {\"instance.parameter\" = [values, ...]}")
        return {}
    result = {}
    for key, values in grid.items():
        inst_name, dot, var_name = key.partition(".")
        if not isinstance(values, list) or not values:
            problem(f"sweep grid '{key}' must be a non-empty list of values", inst_name, var_name or None)
            continue
        if inst_name not in known_names:
            problem(f"sweep grid '{key}': unknown instance{suggest(inst_name, known_names)}", inst_name, var_name)
            continue
        if inst_name in instances:
            for value in values:
                message = parameter_value(instances[inst_name], var_name, value, text=False)[1]
                if message is not None:
                    problem(f"sweep grid: {message}", inst_name, var_name)
                    break
        result[key] = list(values)
    return result


def check_sweep_cases(cases: Any, instances: Mapping[str, Instance], known_names: set[str],
                      problem: ProblemCallback) -> dict[str, dict[str, Any]]:
    """Check the ``[sweep.cases.<name>]`` tables and convert their values.

    Parameters
    ----------
    cases : Any
        The ``cases`` as written, ``{name: {"instance.parameter": value}}`` (None: no cases).
    instances : mapping of str to Instance
        The instances read.
    known_names : set of str
        Every instance the scenario declares.
    problem : callable
        ``problem(message, instance=None, variable=None)``.

    Returns
    -------
    dict of str to dict
        Case name -> ``{"instance.parameter": converted value}``.
    """
    if cases is None:
        return {}
    if not isinstance(cases, dict):
        problem("[sweep] cases must be a table of named tables {\"instance.parameter\" = value}")
        return {}
    result = {}
    for name, values in cases.items():
        if not NAME_RE.match(str(name)):
            problem(f"sweep case '{name}': the name must be an identifier (it names the case's folder)")
            continue
        if not isinstance(values, dict):
            problem(f"sweep case '{name}' must be a table {{\"instance.parameter\" = value}}")
            continue
        converted = {}
        for key, value in values.items():
            inst_name, dot, var_name = str(key).partition(".")
            if not dot or inst_name not in known_names:
                problem(f"sweep case '{name}': '{key}': unknown instance{suggest(inst_name, known_names)}",
                        inst_name, var_name or None)
                continue
            if inst_name not in instances:      # its FMU is already reported
                continue
            converted_value, message = parameter_value(instances[inst_name], var_name, value, text=False)
            if message is not None:
                problem(f"sweep case '{name}': {message}", inst_name, var_name)
                continue
            converted[key] = converted_value
        result[str(name)] = converted
    return result



def check_algebraic_loops(instances: Mapping[str, Instance], connections: Iterable[Connection],
                          problem: ProblemCallback) -> None:
    """Report every algebraic loop, one problem per loop.

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances read.
    connections : iterable of Connection
        Connections between instances read, with existing ends (``check_connections``
        returns them), so that the check runs whatever else is wrong.
    problem : callable
        ``problem(message, instance, variable)``, named after the loop's first output.
    """
    for cycle in find_algebraic_loops(instances, connections):
        signals = ", ".join(f"{i}.{o}" for i, o in cycle)
        problem(f"algebraic loop among direct-feedthrough blocks: {describe_loop(cycle)}"
                f" (through {signals}); break it with a block without direct feedthrough",
                cycle[0][0], cycle[0][1])


def unconnected_input_warnings(instances: Mapping[str, Instance], connections: Iterable[Connection],
                               file_name: str) -> list[str]:
    """A warning for every input no connection sets.

    Parameters
    ----------
    instances : mapping of str to Instance
        The instances read.
    connections : iterable of Connection
        Every connection written (a faulty one, reported as a problem, still counts as
        connecting its target: the input is not what is wrong then).
    file_name : str
        The scenario's file name, to start each warning with.

    Returns
    -------
    list of str
        ``"<file>: input i.u is not connected; it keeps its start value <start>"``, in
        declaration order.
    """
    connected = {(c.target, c.target_variable) for c in connections}
    warnings = []
    for inst in instances.values():
        for name in inst.inputs:
            if (inst.name, name) not in connected:
                start = inst.start_values.get(name, inst.variables[name].start)
                warnings.append(f"{file_name}: input {inst.name}.{name} is not connected;"
                                f" it keeps its start value {start}")
    return warnings
