"""The data model of a system: what the readers produce and the master runs.

Two levels:

* the *raw scenario* (``RawScenario`` of ``RawInstance``): what a scenario file says, as
  written, before any FMU is read: the TOML reader (``orchestrator.system.toml_reader``)
  and the SSP reader (``orchestrator.ssp``) both produce it, with the structural problems
  they found;
* the *validated system* (``System`` of ``Instance``, ``Connection``, ``Experiment``), built
  from a raw scenario by ``orchestrator.system.loader.load_system`` once every FMU's
  interface (``Variable``) is read and every value is checked.

The lowest layer of ``orchestrator.system``: of the project it imports only ``orchestrator.core.errors``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..core.errors import Problem

__all__ = ["ALGORITHMS", "PREDICTORS", "DEFAULT_STEP", "NAME_RE", "CONNECTABLE_TYPES", "RECORDABLE_TYPES",
           "Variable", "Instance", "Connection", "Experiment", "System", "RawInstance", "RawScenario"]

#: The master algorithms an experiment may name.
ALGORITHMS = ("gauss-seidel", "jacobi", "predictor-corrector")
#: The predictors of the predictor-corrector.
PREDICTORS = ("extrapolated", "gauss-seidel")
#: The master (communication) step when a scenario gives none, s.
DEFAULT_STEP = 1e-3
#: What an instance name (and a sweep case name) must match: an identifier, so that
#: ``instance.variable`` is unambiguous.
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: The scalar types a connection may carry (``Variable.type``; FMI 3.0 Float64 and Int32 are
#: read as Real and Integer). Binary and Clock are not connected. Strings are connected but
#: not recorded.
CONNECTABLE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Float32", "Int8", "UInt8", "Int16",
                     "UInt16", "UInt32", "Int64", "UInt64")
#: The types the recorder writes: every connectable one but String.
RECORDABLE_TYPES = tuple(t for t in CONNECTABLE_TYPES if t != "String")


@dataclass(frozen=True)
class Variable:
    """A model variable as declared in an FMU's modelDescription.xml.

    Parameters
    ----------
    name : str
        The variable's name.
    value_reference : int
        Its FMI value reference.
    type : str
        ``"Real"``, ``"Integer"``, ``"Boolean"``, ``"String"``, ``"Enumeration"``, or another
        FMI 3.0 type name (FMI 3.0 Float64 is read as ``"Real"``, Int32 as ``"Integer"``).
    causality : str
        ``"input"``, ``"output"``, ``"parameter"``, ``"local"``, ...
    variability : str
        ``"constant"``, ``"fixed"``, ``"tunable"``, ``"discrete"`` or ``"continuous"``.
    unit : str or None
        Its unit (of the variable, else of its declared type).
    start : Any
        Its start value as fmpy reads it (often text), or None.
    description : str or None
        Its description.
    min, max : float or None
        Its FMI min / max (of the variable, else of its declared type).
    declared_type : str or None
        The name of its type definition (for an Enumeration: which one).
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: Any
    description: str | None
    min: float | None = None
    max: float | None = None
    declared_type: str | None = None


@dataclass
class Instance:
    """One FMU instance of the system, with its interface read from the FMU.

    Parameters
    ----------
    name : str
        The instance's name in the system.
    fmu : pathlib.Path
        Its FMU file.
    parameters : dict of str to Any
        The parameter values the scenario sets (converted to the variables' types).
    start_values : dict of str to Any
        The start values of inputs the scenario sets (kept by inputs left unconnected).
    model_description : fmpy.model_description.ModelDescription
        The FMU's model description.
    variables : dict of str to Variable
        Every variable of the FMU, by name.
    dependencies : dict of str to tuple of str
        Output -> the inputs it depends on directly (FMI ModelStructure).
    multiplier : int, default 1
        Multi-rate: the instance is stepped every ``multiplier`` master steps.
    """

    name: str
    fmu: Path
    parameters: dict[str, Any]
    start_values: dict[str, Any]
    model_description: Any
    variables: dict[str, Variable]
    dependencies: dict[str, tuple[str, ...]]
    multiplier: int = 1

    @property
    def inputs(self) -> list[str]:
        """The names of its inputs, in declaration order."""
        return [v.name for v in self.variables.values() if v.causality == "input"]

    @property
    def outputs(self) -> list[str]:
        """The names of its outputs, in declaration order."""
        return [v.name for v in self.variables.values() if v.causality == "output"]

    @property
    def real_outputs(self) -> list[str]:
        """The names of its outputs of type Real, in declaration order."""
        return [v.name for v in self.variables.values() if v.causality == "output" and v.type == "Real"]

    def recordable_outputs(self) -> list[str]:
        """Every output the master can record.

        Returns
        -------
        list of str
            The names of its outputs of one of the ``RECORDABLE_TYPES``, in declaration order.
        """
        return [v.name for v in self.variables.values() if v.causality == "output" and v.type in RECORDABLE_TYPES]

    @property
    def feedthrough(self) -> bool:
        """True if any output depends directly on an input (the master must order its calls)."""
        return any(self.dependencies.values())


@dataclass(frozen=True)
class Connection:
    """``source.source_variable -> target.target_variable``: the target input takes the source output.

    Parameters
    ----------
    source : str
        The instance whose output is read.
    source_variable : str
        That output.
    target : str
        The instance whose input is set.
    target_variable : str
        That input.
    """

    source: str
    source_variable: str
    target: str
    target_variable: str

    def __str__(self) -> str:
        return f"{self.source}.{self.source_variable} -> {self.target}.{self.target_variable}"


@dataclass
class Experiment:
    """The master's settings; times in s.

    Parameters
    ----------
    stop_time : float
        End of the run, s.
    start_time : float, default 0.0
        Start of the run, s.
    step : float, default DEFAULT_STEP
        The master (communication) step, s.
    algorithm : str, default "gauss-seidel"
        One of ``ALGORITHMS``.
    output_interval : float, optional
        Recording interval, s, a multiple of ``step`` (None: every master step).
    record : list of str, optional
        Recorded columns ``"instance.output"`` (None: every output of a recordable type,
        see ``System.recorded``).
    tolerance : float, optional
        Step-size control of the predictor-corrector (None: fixed step).
    min_step, max_step : float, optional
        Bounds of the adapted step, s (None: ``step / 1000`` and ``output_interval``).
    corrector_iterations : int, default 1
        Predictor-corrector: corrector sweeps per step (0: the predictor alone).
    predictor : str, default "extrapolated"
        Predictor-corrector: one of ``PREDICTORS``.
    """

    stop_time: float
    start_time: float = 0.0
    step: float = DEFAULT_STEP
    algorithm: str = "gauss-seidel"
    output_interval: float | None = None
    record: list[str] | None = None
    tolerance: float | None = None
    min_step: float | None = None
    max_step: float | None = None
    corrector_iterations: int = 1
    predictor: str = "extrapolated"

    @property
    def n_steps(self) -> int:
        """Number of master steps from start_time to stop_time (validated to be whole)."""
        return round((self.stop_time - self.start_time) / self.step)

    @property
    def steps_per_output(self) -> int:
        """Master steps per recorded row (1 without an output interval)."""
        if self.output_interval is None:
            return 1
        return max(1, round(self.output_interval / self.step))


@dataclass
class System:
    """A validated system: instances (in declaration order), connections and experiment.

    Parameters
    ----------
    name : str
        The system's name (the scenario file's stem, or the name an SSP gives).
    description : str
        What the scenario says it is.
    file : pathlib.Path or None
        The scenario file it was read from.
    instances : dict of str to Instance
        The instances by name, in declaration order.
    connections : list of Connection
        Every connection.
    experiment : Experiment
        The master's settings.
    sweep : dict of str to list, optional
        The ``[sweep]`` grid, ``{"instance.parameter": [values, ...]}``.
    warnings : list of str, optional
        What was found questionable but runs (e.g. an unconnected input).
    sweep_cases : dict of str to dict, optional
        The ``[sweep.cases]``: case name -> ``{"instance.parameter": value}``.
    """

    name: str
    description: str
    file: Path | None
    instances: dict[str, Instance]
    connections: list[Connection]
    experiment: Experiment
    sweep: dict[str, list] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    sweep_cases: dict[str, dict[str, Any]] = field(default_factory=dict)

    def source_of(self, instance: str, input_name: str) -> Connection | None:
        """The connection that sets an input.

        Parameters
        ----------
        instance : str
            The instance.
        input_name : str
            One of its inputs.

        Returns
        -------
        Connection or None
            The connection whose target it is, None if it is not connected.
        """
        for c in self.connections:
            if c.target == instance and c.target_variable == input_name:
                return c
        return None

    @property
    def recorded(self) -> list[str]:
        """Recorded columns ``<instance>.<variable>``, in order (default: every output of a recordable
        type, ``RECORDABLE_TYPES``: Real and the integer, Enumeration and Boolean ones; not String)."""
        if self.experiment.record is not None:
            return list(self.experiment.record)
        return [f"{i.name}.{o}" for i in self.instances.values() for o in i.recordable_outputs()]

    @property
    def parameter_values(self) -> dict[str, Any]:
        """Every parameter the scenario (and its overrides) sets, as ``{"instance.name": value}``."""
        return {f"{i.name}.{p}": v for i in self.instances.values() for p, v in i.parameters.items()}


@dataclass
class RawInstance:
    """One instance as a scenario file declares it, before its FMU is read.

    Parameters
    ----------
    name : str
        The instance's name.
    fmu : str or None
        The FMU's path as written (None when missing; that is reported).
    folder : pathlib.Path
        The folder of the file that named the FMU (a relative path resolves there first).
    file : pathlib.Path
        The file that declared the instance last (for messages).
    parameters : dict of str to Any
        Parameter values as written.
    start : dict of str to Any
        Start values of inputs as written.
    rate : dict of str to Any, optional
        ``step_multiplier`` / ``communication_step``, as written.
    text_values : bool, default False
        True: the values are text to parse by the variables' types; a TOML file's and an
        SSP's values are typed.
    """

    name: str
    fmu: str | None
    folder: Path
    file: Path
    parameters: dict[str, Any]
    start: dict[str, Any]
    rate: dict[str, Any] = field(default_factory=dict)
    text_values: bool = False


@dataclass
class RawScenario:
    """A scenario file as written (``base`` scenarios merged), with its structural problems.

    Parameters
    ----------
    file : pathlib.Path
        The scenario file.
    description : str
        Its description.
    instances : list of RawInstance
        Its instances, in declaration order.
    connections : list or None
        The connections as written (``"a.output -> b.input"`` strings; None: none given).
    experiment : dict
        The ``[experiment]`` keys as written.
    sweep : dict
        The ``[sweep]`` keys as written (``grid``, ``cases``).
    problems : list of Problem
        The structural problems found while reading.
    name : str, optional
        The system's name if the file gives one (SSP), else None (the file's stem is used).
    """

    file: Path
    description: str
    instances: list[RawInstance]
    connections: list | None
    experiment: dict
    sweep: dict
    problems: list[Problem]
    name: str | None = None
