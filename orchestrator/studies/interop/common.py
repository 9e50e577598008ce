"""What the cross-tool runners, the replica and the cross check share: the tool names, the
install hints, each tool's calling order, the result type and the checks on the system."""
from __future__ import annotations

import numpy as np

from ...core.errors import ToolError
from ...results.recorder import Results

TOOLS = ("libcosim", "ecos", "fmpy-ssp")
INSTALL_HINTS = {
    "libcosim": "pip install libcosimpy",
    "ecos": "pip install ecospy  (and, on Debian/Ubuntu: apt-get install -y libtbb12)",
    "fmpy-ssp": "pip install fmpy lxml",
}
#: How each tool's calling order is reproduced by ``plain_jacobi``:
#: (initial inputs, time arithmetic, outputs read again after the inputs are set).
TOOL_CALLING_ORDER = {
    "libcosim": ("propagated", "nanoseconds", False),
    "ecos": ("propagated", "accumulated", True),
    "fmpy-ssp": ("zero", "accumulated", False),
}


class ToolUnavailable(RuntimeError):
    """The tool's Python package (or a library it needs) cannot be loaded."""


def tool_results(source: str, time: np.ndarray, columns: list[str], data: np.ndarray,
                 wall_time_s: float = 0.0) -> Results:
    """The values one master computed at the communication points t_1 .. t_n (after each step).

    Parameters
    ----------
    source : str
        Which master computed them (``"libcosim"``, ``"orchestrator (jacobi)"``, ...).
    time : numpy.ndarray
        The communication points, s.
    columns : list of str
        ``<instance>.<output>`` names.
    data : numpy.ndarray
        The values, shape ``(len(time), len(columns))``.
    wall_time_s : float, optional
        Wall-clock time of the run, s.

    Returns
    -------
    Results
        The values, with ``metrics = {"source": source, "wall_time_s": wall_time_s}``.
    """
    return Results(time, list(columns), data, {"source": source, "wall_time_s": float(wall_time_s)})


def position_columns(system) -> list[str]:
    """``<plant>.x/y/z`` of every instance with outputs x, y, z that are not a measurement of them
    (the Quadrotor, not the Sensor with its inputs ``x_in ...``).

    Parameters
    ----------
    system : System
        The system; an instance counts if it has the Real outputs ``x``, ``y`` and ``z`` and no
        input ``x_in``.

    Returns
    -------
    list of str
        ``<instance>.x``, ``<instance>.y``, ``<instance>.z`` per such instance, in the system's
        instance order; empty if there is none.
    """
    columns = []
    for inst in system.instances.values():
        if all(v in inst.real_outputs for v in ("x", "y", "z")) and "x_in" not in inst.inputs:
            columns += [f"{inst.name}.{v}" for v in ("x", "y", "z")]
    return columns


def all_outputs(system) -> list[str]:
    """Every Real output of every instance: the columns ``cross_check`` compares by default.

    Parameters
    ----------
    system : System
        The system.

    Returns
    -------
    list of str
        ``<instance>.<output>`` names, in instance order and each instance's output order.
    """
    return [f"{i.name}.{o}" for i in system.instances.values() for o in i.real_outputs]


def check_steps(system) -> tuple[int, float, float]:
    """(steps, start time, step); a ToolError for a system the cross-checks do not drive: they
    compare Real trajectories and wire Real connections only (docs/fmi-support.md).

    Parameters
    ----------
    system : System
        A validated system.

    Returns
    -------
    tuple of (int, float, float)
        The experiment's number of steps, start time (s) and step (s).

    Raises
    ------
    ToolError
        For the first connection whose source variable is not Real, naming it and its type.
    """
    for c in system.connections:
        kind = system.instances[c.source].variables[c.source_variable].type
        if kind != "Real":
            raise ToolError(f"connection '{c}' is {kind}: the cross-tool checks handle Real connections only")
    exp = system.experiment
    return exp.n_steps, exp.start_time, exp.step


def parameter_items(system):
    """(instance, variable, value) of every parameter and input start value the system sets.

    Parameters
    ----------
    system : System
        A validated system.

    Yields
    ------
    tuple
        ``(instance, variable, value)``: the system's instance, the FMU's variable (with its
        ``name``, ``type`` and ``value_reference``) and the value set; per instance the input
        start values first, then the parameters (a parameter given as both counts once, with
        its parameter value, at its start value's place).
    """
    for inst in system.instances.values():
        for name, value in {**inst.start_values, **inst.parameters}.items():
            yield inst, inst.variables[name], value


def check_applied(tool: str, read_back: dict[str, float], system) -> None:
    """Check that a tool applied the system's parameter and input start values.

    Parameters
    ----------
    tool : str
        The tool's name, for the message.
    read_back : dict of str to float
        The values the tool reports, by ``<instance>.<variable>``; variables not in it are not
        checked.
    system : System
        The system whose values (``parameter_items``) are expected, compared exactly.

    Raises
    ------
    ToolError
        Naming every variable whose value differs, with the value read and the one expected.
    """
    wrong = []
    for inst, var, value in parameter_items(system):
        key = f"{inst.name}.{var.name}"
        if key in read_back and read_back[key] != value:
            wrong.append(f"{key} = {read_back[key]!r}, expected {value!r}")
    if wrong:
        raise ToolError(f"{tool} did not apply the parameter values: " + "; ".join(wrong))


