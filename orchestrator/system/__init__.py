"""The system description: scenario (TOML or SSP) -> validated ``System``, and its graph algorithms.

A scenario names FMU instances, their parameters and start values, the connections
``A.output -> B.input`` and the experiment (stop time, master step, algorithm, recording);
``orchestrator.system.toml_reader`` describes the TOML format, ``orchestrator.ssp`` the
SSP 1.0 one. ``load_system`` reads every FMU's modelDescription.xml before anything runs and
reports every problem at once in one ``ConfigurationError``.

Layers (a module imports only modules of the layers below its own, never one above or
beside it)::

    loader        load_system, default_fmu_dirs, parse_assignment
    checks        values, connections, sweeps, algebraic loops, unconnected inputs
    experiment, capabilities, toml_reader, graph
                  [experiment] -> Experiment and step multipliers; the <CoSimulation>
                  flags the master needs; TOML scenario -> RawScenario and the shipped
                  scenarios; algebraic loops and plan_schedule (the calling order)
    interface     modelDescription.xml -> Variables; value conversion
    model, domains, preflight
                  System, Instance, Connection, Variable, Experiment, RawScenario, RawInstance;
                  the parameter domains; the checks before a flight (output folder, recording)
    ------------  below the package: orchestrator.core (errors), orchestrator.fmi (fmu_check)

``orchestrator.ssp`` builds on ``model`` and ``interface`` only (and ``orchestrator.core.errors``,
``orchestrator.core.fmi_metadata``); the loader imports it, inside ``load_system``, to read an
``.ssp`` or ``.ssd`` scenario, so there is no cycle.

The names other modules use are re-exported here: ``from orchestrator.system import X``.
"""
from __future__ import annotations

from ..core.errors import ConfigurationError, Problem
from .graph import (Schedule, describe_loop, feedthrough_graph, find_algebraic_loops, plan_schedule,
                    strongly_connected_components)
from .interface import FMI3_TYPES, FMI_VERSIONS, convert_value, read_interface
from .loader import REPO_ROOT, default_fmu_dirs, load_system, parse_assignment
from .model import (ALGORITHMS, CONNECTABLE_TYPES, DEFAULT_STEP, NAME_RE, PREDICTORS, RECORDABLE_TYPES, Connection,
                    Experiment, Instance, RawInstance, RawScenario, System, Variable)
from .toml_reader import SCENARIO_DIR, read_toml_scenario, resolve_scenario, scenario_summary, shipped_scenarios

__all__ = ["ConfigurationError", "Problem", "describe_loop", "find_algebraic_loops", "Schedule", "feedthrough_graph",
           "plan_schedule", "strongly_connected_components", "FMI3_TYPES", "FMI_VERSIONS", "convert_value",
           "read_interface", "REPO_ROOT", "default_fmu_dirs", "load_system", "parse_assignment", "ALGORITHMS",
           "CONNECTABLE_TYPES", "DEFAULT_STEP", "NAME_RE", "PREDICTORS", "RECORDABLE_TYPES", "Connection",
           "Experiment", "Instance", "RawInstance", "RawScenario", "System", "Variable", "SCENARIO_DIR",
           "read_toml_scenario", "resolve_scenario", "scenario_summary", "shipped_scenarios"]
